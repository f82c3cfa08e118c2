//! Reading a URDF into a [`SerialArm`]: the whole file as a serial chain, or
//! the chain between two named links with everything that hangs off it
//! welded on ([`weld`]); every error names the file and the joint or link.

use std::path::Path;

use nalgebra::Matrix3;

use crate::sim::arm::{
    compose, weld, ChainSelect, JointSpec, LinkSpec, Pose, RobotError, SerialArm, Shape, Visual, NJ,
};

fn invalid(path: &Path, what: &'static str, name: &str, msg: String) -> RobotError {
    RobotError::Invalid { path: path.to_path_buf(), what, name: name.to_string(), msg }
}

fn pose(o: &urdf_rs::Pose) -> Pose {
    Pose { xyz: o.xyz.0, rpy: o.rpy.0 }
}

/// Link and joint names unique; every joint names links that exist.
fn check_names(robot: &urdf_rs::Robot, path: &Path) -> Result<(), RobotError> {
    let mut seen = std::collections::BTreeSet::new();
    for l in &robot.links {
        if !seen.insert(l.name.as_str()) {
            return Err(invalid(path, "link", &l.name, "name is used twice".into()));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    for j in &robot.joints {
        if !seen.insert(j.name.as_str()) {
            return Err(invalid(path, "joint", &j.name, "name is used twice".into()));
        }
        for l in [&j.parent.link, &j.child.link] {
            if !robot.links.iter().any(|k| &k.name == l) {
                return Err(invalid(path, "joint", &j.name, format!("refers to unknown link '{l}'")));
            }
        }
    }
    Ok(())
}

/// The root link and the joints from it to the tip: one root, every link
/// parent of at most one joint and child of at most one, all connected.
fn serial_chain<'a>(robot: &'a urdf_rs::Robot, path: &Path) -> Result<(&'a str, Vec<&'a urdf_rs::Joint>), RobotError> {
    let not_serial = |msg: String| RobotError::NotSerial { path: path.to_path_buf(), msg };
    let roots: Vec<&str> = robot
        .links
        .iter()
        .filter(|l| !robot.joints.iter().any(|j| j.child.link == l.name))
        .map(|l| l.name.as_str())
        .collect();
    if roots.len() != 1 {
        return Err(not_serial(format!("expected one root link, found {} ({})", roots.len(), roots.join(", "))));
    }
    for l in &robot.links {
        let children: Vec<&str> =
            robot.joints.iter().filter(|j| j.parent.link == l.name).map(|j| j.name.as_str()).collect();
        if children.len() > 1 {
            let links: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).collect();
            return Err(not_serial(format!(
                "link '{}' branches into joints {}; choose the {NJ}-joint chain with [robot] base_link and tip_link (links: {})",
                l.name,
                children.join(", "),
                links.join(", ")
            )));
        }
        if robot.joints.iter().filter(|j| j.child.link == l.name).count() > 1 {
            return Err(invalid(path, "link", &l.name, "is the child of more than one joint".into()));
        }
    }
    let mut chain = Vec::new();
    let mut cur = roots[0];
    while let Some(j) = robot.joints.iter().find(|j| j.parent.link == cur) {
        if chain.len() > robot.joints.len() {
            return Err(not_serial("the joints form a cycle".into()));
        }
        chain.push(j);
        cur = j.child.link.as_str();
    }
    if chain.len() != robot.joints.len() {
        return Err(not_serial("some joints are not connected to the root link".into()));
    }
    Ok((roots[0], chain))
}

/// A link's mass, centre of mass, inertia (checked for a moving link:
/// positive mass, positive-definite inertia obeying the triangle inequality)
/// and its primitive visuals (meshes are not drawn).
fn link_spec(l: &urdf_rs::Link, moving: bool, path: &Path) -> Result<LinkSpec, RobotError> {
    let m = l.inertial.mass.value;
    let i = &l.inertial.inertia;
    let inertia = [i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz];
    if moving {
        if !(m.is_finite() && m > 0.0) {
            return Err(invalid(path, "link", &l.name, format!("mass must be positive, got {m}")));
        }
        let mat = Matrix3::new(i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz);
        if inertia.iter().any(|v| !v.is_finite()) {
            return Err(invalid(path, "link", &l.name, "inertia has a non-finite entry".into()));
        }
        let ev = mat.symmetric_eigenvalues();
        let (a, b, c) = (ev[0], ev[1], ev[2]);
        if ev.iter().any(|&e| e <= 0.0) {
            return Err(invalid(
                path,
                "link",
                &l.name,
                format!("inertia must be positive definite, principal moments are {a:.3e}, {b:.3e}, {c:.3e}"),
            ));
        }
        let tol = 1e-9 * (a + b + c);
        if a + b + tol < c || a + c + tol < b || b + c + tol < a {
            return Err(invalid(
                path,
                "link",
                &l.name,
                format!("principal moments {a:.3e}, {b:.3e}, {c:.3e} violate the triangle inequality"),
            ));
        }
    }
    let mut visuals = Vec::new();
    for v in &l.visual {
        let shape = match &v.geometry {
            urdf_rs::Geometry::Box { size } => Shape::Box { size: size.0 },
            urdf_rs::Geometry::Cylinder { radius, length } => Shape::Cylinder { radius: *radius, length: *length },
            urdf_rs::Geometry::Capsule { radius, length } => Shape::Capsule { radius: *radius, length: *length },
            urdf_rs::Geometry::Sphere { radius } => Shape::Sphere { radius: *radius },
            // meshes are not drawn; the dynamics do not depend on visuals
            urdf_rs::Geometry::Mesh { .. } => continue,
        };
        visuals.push(Visual { origin: pose(&v.origin), shape });
    }
    Ok(LinkSpec { name: l.name.clone(), mass: m, com: pose(&l.inertial.origin), inertia, visuals })
}

/// A revolute joint with a unit axis and finite, positive limits.
fn revolute(j: &urdf_rs::Joint, path: &Path) -> Result<JointSpec, RobotError> {
    let lim = &j.limit;
    let ax = j.axis.xyz.0;
    let norm = (ax[0] * ax[0] + ax[1] * ax[1] + ax[2] * ax[2]).sqrt();
    if !(norm.is_finite() && norm > 1e-9) {
        return Err(invalid(path, "joint", &j.name, "axis is zero".into()));
    }
    if !(lim.lower.is_finite() && lim.upper.is_finite() && lim.lower < lim.upper) {
        return Err(invalid(
            path,
            "joint",
            &j.name,
            format!("limit lower < upper expected, got {} and {}", lim.lower, lim.upper),
        ));
    }
    if !(lim.effort > 0.0 && lim.effort.is_finite()) {
        return Err(invalid(path, "joint", &j.name, format!("effort limit must be positive, got {}", lim.effort)));
    }
    if !(lim.velocity > 0.0 && lim.velocity.is_finite()) {
        return Err(invalid(path, "joint", &j.name, format!("velocity limit must be positive, got {}", lim.velocity)));
    }
    Ok(JointSpec {
        name: j.name.clone(),
        origin: pose(&j.origin),
        axis: [ax[0] / norm, ax[1] / norm, ax[2] / norm],
        lower: lim.lower,
        upper: lim.upper,
        effort: lim.effort,
        velocity: lim.velocity,
    })
}

impl SerialArm {
    /// Reads and checks a URDF file (the whole file is the arm).
    pub fn from_path(path: &Path) -> Result<SerialArm, RobotError> {
        Self::from_path_chain(path, &ChainSelect::default())
    }

    /// Reads a URDF file and selects the arm's chain from it.
    pub fn from_path_chain(path: &Path, sel: &ChainSelect) -> Result<SerialArm, RobotError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| RobotError::Read { path: path.to_path_buf(), msg: e.to_string() })?;
        Self::from_urdf_chain(&text, path, sel)
    }

    /// Parses and checks URDF text; `path` is used in error messages.
    pub fn from_urdf_str(text: &str, path: &Path) -> Result<SerialArm, RobotError> {
        Self::from_urdf_chain(text, path, &ChainSelect::default())
    }

    /// Parses URDF text and takes the chain from `sel.base_link` to
    /// `sel.tip_link` as the arm: everything beyond the tip (and any part
    /// fixed to a moving link off the chain) is welded to its link — mass,
    /// centre of mass and inertia added, at the joints' zero position;
    /// links above the base are dropped (the base is fixed to the world).
    pub fn from_urdf_chain(text: &str, path: &Path, sel: &ChainSelect) -> Result<SerialArm, RobotError> {
        let robot = urdf_rs::read_from_string(text)
            .map_err(|e| RobotError::Parse { path: path.to_path_buf(), msg: e.to_string().replace('\n', " ") })?;
        check_names(&robot, path)?;
        if sel.base_link.is_some() || sel.tip_link.is_some() {
            return chain_arm(&robot, path, sel);
        }
        let (root, chain) = serial_chain(&robot, path)?;
        let link_of = |name: &str| robot.links.iter().find(|l| l.name == name).expect("checked above");
        let base = link_spec(link_of(root), false, path)?;
        let mut joints = Vec::new();
        let mut links = Vec::new();
        let mut tool = Pose { xyz: [0.0; 3], rpy: [0.0; 3] };
        let mut in_tool = false;
        for j in &chain {
            match j.joint_type {
                urdf_rs::JointType::Revolute => {
                    if in_tool {
                        return Err(invalid(
                            path,
                            "joint",
                            &j.name,
                            "revolute joint after a fixed joint; fixed joints are only allowed at the tip (tool frame)"
                                .into(),
                        ));
                    }
                    joints.push(revolute(j, path)?);
                    links.push(link_spec(link_of(&j.child.link), true, path)?);
                }
                urdf_rs::JointType::Fixed => {
                    if joints.is_empty() {
                        return Err(invalid(
                            path,
                            "joint",
                            &j.name,
                            "fixed joint before the first revolute joint; put the base pose in the base link".into(),
                        ));
                    }
                    let child = link_of(&j.child.link);
                    if child.inertial.mass.value > 0.0 {
                        return Err(invalid(
                            path,
                            "link",
                            &child.name,
                            "links after the last revolute joint (the tool frame) must be massless; merge their mass into the last link".into(),
                        ));
                    }
                    in_tool = true;
                    tool = compose(&tool, &pose(&j.origin));
                }
                ref other => {
                    return Err(invalid(
                        path,
                        "joint",
                        &j.name,
                        format!("type {other:?} is not supported; harness needs revolute joints with limits"),
                    ))
                }
            }
        }
        if joints.len() != NJ {
            return Err(RobotError::DofCount { path: path.to_path_buf(), expected: NJ, got: joints.len() });
        }
        Ok(SerialArm {
            name: robot.name.clone(),
            source: path.to_path_buf(),
            base,
            joints,
            links,
            tool,
            last_unwelded: None,
            welded: Vec::new(),
        })
    }
}

/// The arm between `sel.base_link` (default: the root) and `sel.tip_link`
/// of a URDF tree, with what hangs off it welded on.
fn chain_arm(robot: &urdf_rs::Robot, path: &Path, sel: &ChainSelect) -> Result<SerialArm, RobotError> {
    let (base, tip, chain) = chain_of(robot, path, sel)?;
    let base_spec = link_spec(link_in(robot, base).expect("checked"), false, path)?;
    let (joints, mut links, tool, tip_parts) = moving_links(robot, path, base, tip, &chain)?;
    let (last_unwelded, welded) = weld_hanging(robot, path, (base, tip), &chain, tip_parts, &mut links)?;
    let name = format!("{} ({base} to {tip})", robot.name);
    Ok(SerialArm { name, source: path.to_path_buf(), base: base_spec, joints, links, tool, last_unwelded, welded })
}

/// The links of a URDF, comma-separated (for errors that ask to choose one).
fn link_names(robot: &urdf_rs::Robot) -> String {
    robot.links.iter().map(|l| l.name.as_str()).collect::<Vec<_>>().join(", ")
}

fn link_in<'r>(robot: &'r urdf_rs::Robot, name: &str) -> Option<&'r urdf_rs::Link> {
    robot.links.iter().find(|l| l.name == name)
}

fn not_serial(path: &Path, msg: String) -> RobotError {
    RobotError::NotSerial { path: path.to_path_buf(), msg }
}

/// The base link, the tip link and the joints between them, base first.
fn chain_of<'r>(
    robot: &'r urdf_rs::Robot,
    path: &Path,
    sel: &'r ChainSelect,
) -> Result<(&'r str, &'r str, Vec<&'r urdf_rs::Joint>), RobotError> {
    for (key, v) in [("base_link", &sel.base_link), ("tip_link", &sel.tip_link)] {
        if let Some(n) = v {
            if link_in(robot, n).is_none() {
                let msg = format!("[robot] {key} '{n}' is not a link of the URDF (links: {})", link_names(robot));
                return Err(not_serial(path, msg));
            }
        }
    }
    for l in &robot.links {
        if robot.joints.iter().filter(|j| j.child.link == l.name).count() > 1 {
            return Err(invalid(path, "link", &l.name, "is the child of more than one joint".into()));
        }
    }
    let parent_joint = |link: &str| robot.joints.iter().find(|j| j.child.link == link);
    let roots: Vec<&str> = robot.links.iter().map(|l| l.name.as_str()).filter(|n| parent_joint(n).is_none()).collect();
    let base = match &sel.base_link {
        Some(b) => b.as_str(),
        None if roots.len() == 1 => roots[0],
        None => {
            return Err(not_serial(path, format!("several root links ({}); set [robot] base_link", roots.join(", "))))
        }
    };
    let Some(tip) = sel.tip_link.as_deref() else {
        let msg = format!("[robot] base_link is set without tip_link (links: {})", link_names(robot));
        return Err(not_serial(path, msg));
    };
    // from the tip up to the base
    let mut up: Vec<&urdf_rs::Joint> = Vec::new();
    let mut cur = tip;
    while cur != base {
        let Some(j) = parent_joint(cur) else {
            let msg = format!("tip_link '{tip}' is not below base_link '{base}' (links: {})", link_names(robot));
            return Err(not_serial(path, msg));
        };
        if up.len() > robot.joints.len() {
            return Err(not_serial(path, "the joints form a cycle".into()));
        }
        up.push(j);
        cur = j.parent.link.as_str();
    }
    up.reverse();
    Ok((base, tip, up))
}

/// Parts below the tip, with their pose on the last moving link.
type TipParts<'r> = Vec<(Pose, &'r urdf_rs::Link)>;

/// The chain's revolute joints and moving links, the tool pose and the
/// parts fixed below the last revolute joint; exactly [`NJ`] revolute joints.
fn moving_links<'r>(
    robot: &'r urdf_rs::Robot,
    path: &Path,
    base: &str,
    tip: &str,
    chain: &[&'r urdf_rs::Joint],
) -> Result<(Vec<JointSpec>, Vec<LinkSpec>, Pose, TipParts<'r>), RobotError> {
    let mut joints = Vec::new();
    let mut links: Vec<LinkSpec> = Vec::new();
    let mut tool = Pose { xyz: [0.0; 3], rpy: [0.0; 3] };
    let mut tip_parts: TipParts<'r> = Vec::new();
    for j in chain {
        match j.joint_type {
            urdf_rs::JointType::Revolute => {
                if !tip_parts.is_empty() {
                    return Err(invalid(
                        path,
                        "joint",
                        &j.name,
                        "revolute joint after a fixed joint of the chain; fixed joints are only allowed after the last revolute joint".into(),
                    ));
                }
                joints.push(revolute(j, path)?);
                links.push(link_spec(link_in(robot, &j.child.link).expect("checked"), true, path)?);
            }
            urdf_rs::JointType::Fixed if !joints.is_empty() => {
                tool = compose(&tool, &pose(&j.origin));
                tip_parts.push((tool, link_in(robot, &j.child.link).expect("checked")));
            }
            urdf_rs::JointType::Fixed => {
                return Err(invalid(
                    path,
                    "joint",
                    &j.name,
                    "fixed joint between base_link and the first revolute joint; choose the link it carries as base_link".into(),
                ))
            }
            ref other => {
                return Err(invalid(
                    path,
                    "joint",
                    &j.name,
                    format!("type {other:?} on the chain from base_link to tip_link; the arm needs revolute joints (choose another tip_link: links {})", link_names(robot)),
                ))
            }
        }
    }
    if joints.len() != NJ {
        return Err(not_serial(
            path,
            format!(
                "the chain from '{base}' to '{tip}' has {} revolute joints, harness needs {NJ} (links: {})",
                joints.len(),
                link_names(robot)
            ),
        ));
    }
    Ok((joints, links, tool, tip_parts))
}

/// Welds what hangs off the chain into the moving links: below the tip,
/// anything (at zero joint positions); off a moving link, fixed parts only.
/// Returns the last link as it was before welding (if anything was welded to
/// it) and the welded links with the index of the link they went into.
fn weld_hanging<'r>(
    robot: &'r urdf_rs::Robot,
    path: &Path,
    (base, tip): (&str, &str),
    chain: &[&'r urdf_rs::Joint],
    tip_parts: TipParts<'r>,
    links: &mut [LinkSpec],
) -> Result<WeldResult, RobotError> {
    let on_chain: Vec<&str> = std::iter::once(base).chain(chain.iter().map(|j| j.child.link.as_str())).collect();
    let mut welded: Vec<(String, usize)> = Vec::new();
    let mut parts: Vec<TipParts<'r>> = vec![Vec::new(); NJ];
    parts[NJ - 1] = tip_parts;
    // chain[k] is the k-th revolute joint for k < NJ (fixed joints only follow them)
    for (ci, owner) in on_chain.iter().enumerate().skip(1) {
        // the moving link a chain link belongs to, and its pose there
        let (link_ix, at) = if ci <= NJ {
            (ci - 1, Pose { xyz: [0.0; 3], rpy: [0.0; 3] })
        } else {
            (NJ - 1, parts[NJ - 1].iter().find(|(_, l)| l.name == *owner).map(|p| p.0).expect("tip part"))
        };
        // from the last moving link on, anything hanging off is welded
        let below_tip = ci >= NJ;
        let mut stack: Vec<(Pose, &str)> = vec![(at, owner)];
        while let Some((p, name)) = stack.pop() {
            for j in robot.joints.iter().filter(|j| j.parent.link == name && !on_chain.contains(&j.child.link.as_str()))
            {
                if !below_tip && !matches!(j.joint_type, urdf_rs::JointType::Fixed) {
                    return Err(not_serial(path, format!(
                        "link '{name}' carries the moving joint '{}' off the chain from '{base}' to '{tip}'; only fixed parts can be welded to the arm's middle links",
                        j.name
                    )));
                }
                let cp = compose(&p, &pose(&j.origin));
                let child = link_in(robot, &j.child.link).expect("checked");
                parts[link_ix].push((cp, child));
                stack.push((cp, child.name.as_str()));
            }
        }
    }
    let mut last_unwelded = None;
    for (i, ps) in parts.iter().enumerate() {
        if ps.is_empty() {
            continue;
        }
        if i == NJ - 1 {
            last_unwelded = Some(links[i].clone());
        }
        for (p, l) in ps {
            let spec = link_spec(l, false, path)?;
            if !(spec.mass.is_finite() && spec.mass >= 0.0) {
                return Err(invalid(
                    path,
                    "link",
                    &l.name,
                    format!("mass must be zero or positive, got {}", spec.mass),
                ));
            }
            links[i] = weld(&links[i], &spec, p);
            welded.push((l.name.clone(), i));
        }
    }
    Ok((last_unwelded, welded))
}

/// What welding leaves: the last link before it, and each welded link with its link index.
type WeldResult = (Option<LinkSpec>, Vec<(String, usize)>);
