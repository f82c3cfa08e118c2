//! Robot description: a URDF (read with urdf-rs) checked to be a serial arm
//! with [`NJ`] revolute joints, turned into flat arrays ([`SerialArm`]) and
//! into the MJCF text that MuJoCo compiles.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, UnitQuaternion};

/// Number of actuated joints: the SARCOS layout has 7.
pub const NJ: usize = 7;

/// The SARCOS joints, in the order of the data's columns.
pub const SARCOS_JOINTS: [&str; NJ] = [
    "shoulder_flexion",
    "shoulder_abduction",
    "humeral_rotation",
    "elbow",
    "wrist_rotation",
    "wrist_flexion",
    "wrist_abduction",
];

/// Errors in a robot description. Each names the file and the joint or link.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("cannot read URDF: {msg}: {path}")]
    Read { path: PathBuf, msg: String },
    #[error("URDF is not valid: {msg}: {path}")]
    Parse { path: PathBuf, msg: String },
    #[error("URDF {what} '{name}': {msg}: {path}")]
    Invalid { path: PathBuf, what: &'static str, name: String, msg: String },
    #[error("URDF is not a serial arm: {msg}: {path}")]
    NotSerial { path: PathBuf, msg: String },
    #[error("URDF has {got} revolute joints, harness needs a {expected}-DoF arm: {path}")]
    DofCount { path: PathBuf, expected: usize, got: usize },
}

/// A rigid transform given as URDF xyz + rpy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub xyz: [f64; 3],
    pub rpy: [f64; 3],
}

impl Pose {
    /// Quaternion (w, x, y, z) of the URDF roll-pitch-yaw (R = Rz·Ry·Rx).
    pub fn quat_wxyz(&self) -> [f64; 4] {
        let q = UnitQuaternion::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]);
        [q.w, q.i, q.j, q.k]
    }
}

/// Visual shapes (also used for recordings). Sizes in m.
#[derive(Clone, Debug, PartialEq)]
pub enum Shape {
    Box { size: [f64; 3] },
    Cylinder { radius: f64, length: f64 },
    Capsule { radius: f64, length: f64 },
    Sphere { radius: f64 },
}

#[derive(Clone, Debug, PartialEq)]
pub struct Visual {
    pub origin: Pose,
    pub shape: Shape,
}

/// One link: mass (kg), centre of mass and inertia (kg m², about the COM in the inertial frame).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkSpec {
    pub name: String,
    pub mass: f64,
    pub com: Pose,
    /// ixx, iyy, izz, ixy, ixz, iyz
    pub inertia: [f64; 6],
    pub visuals: Vec<Visual>,
}

impl LinkSpec {
    /// Inertia about the COM expressed in the link frame (R·I·Rᵀ):
    /// ixx, iyy, izz, ixy, ixz, iyz (MJCF `fullinertia` order).
    pub fn body_frame_inertia(&self) -> [f64; 6] {
        let [xx, yy, zz, xy, xz, yz] = self.inertia;
        let i = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
        let r =
            UnitQuaternion::from_euler_angles(self.com.rpy[0], self.com.rpy[1], self.com.rpy[2]).to_rotation_matrix();
        let b = r.matrix() * i * r.matrix().transpose();
        [b[(0, 0)], b[(1, 1)], b[(2, 2)], b[(0, 1)], b[(0, 2)], b[(1, 2)]]
    }
}

/// One revolute joint; its frame is the child link's frame.
#[derive(Clone, Debug, PartialEq)]
pub struct JointSpec {
    pub name: String,
    pub origin: Pose,
    pub axis: [f64; 3],
    /// rad
    pub lower: f64,
    /// rad
    pub upper: f64,
    /// N m
    pub effort: f64,
    /// rad/s
    pub velocity: f64,
}

/// A checked serial arm: base link, then `NJ` (joint, child link) pairs from base to tip.
#[derive(Clone, Debug)]
pub struct SerialArm {
    pub name: String,
    pub source: PathBuf,
    pub base: LinkSpec,
    pub joints: Vec<JointSpec>,
    pub links: Vec<LinkSpec>,
    /// End-effector frame relative to the last link (from trailing fixed joints).
    pub tool: Pose,
    /// The last link as the URDF gives it, when `links[NJ - 1]` also carries
    /// the rigid parts welded to it (what hangs beyond `[robot] tip_link`).
    pub last_unwelded: Option<LinkSpec>,
    /// Links welded to a moving link: (name, moving link index).
    pub welded: Vec<(String, usize)>,
}

/// Which part of a URDF is the arm: `[robot] base_link` / `tip_link`.
#[derive(Clone, Debug, Default)]
pub struct ChainSelect {
    pub base_link: Option<String>,
    pub tip_link: Option<String>,
}

/// Options for the MJCF that is generated from the arm.
#[derive(Clone, Debug)]
pub struct MjcfOptions {
    /// Integration step, s.
    pub timestep: f64,
    /// Gravity, m/s².
    pub gravity: [f64; 3],
    /// Reflected rotor inertia per joint, kg m².
    pub armature: [f64; NJ],
    /// Multiplies every link mass and inertia (parameter error of a nominal model).
    pub mass_scale: [f64; NJ],
    /// Joint limits as constraints (`limited="true"`).
    pub joint_limits: bool,
    /// A point mass (kg) at an offset (m, in the tool frame) from the tool
    /// point, rigidly attached to the last link; None for no payload.
    pub payload: Option<(f64, [f64; 3])>,
    /// Point masses rigidly on links (bodies the nominal description lacks).
    pub extra_bodies: Vec<crate::sim::nominal::UnmodelledBody>,
}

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

/// Name of the end-effector site in the generated MJCF.
pub const EE_SITE: &str = "end_effector";

fn compose(a: &Pose, b: &Pose) -> Pose {
    let qa = UnitQuaternion::from_euler_angles(a.rpy[0], a.rpy[1], a.rpy[2]);
    let qb = UnitQuaternion::from_euler_angles(b.rpy[0], b.rpy[1], b.rpy[2]);
    let p = nalgebra::Vector3::from(a.xyz) + qa * nalgebra::Vector3::from(b.xyz);
    let (r, pi, y) = (qa * qb).euler_angles();
    Pose { xyz: [p.x, p.y, p.z], rpy: [r, pi, y] }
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

    pub fn joint_names(&self) -> Vec<&str> {
        self.joints.iter().map(|j| j.name.as_str()).collect()
    }
    pub fn lower(&self) -> [f64; NJ] {
        std::array::from_fn(|i| self.joints[i].lower)
    }
    pub fn upper(&self) -> [f64; NJ] {
        std::array::from_fn(|i| self.joints[i].upper)
    }
    pub fn effort(&self) -> [f64; NJ] {
        std::array::from_fn(|i| self.joints[i].effort)
    }
    pub fn velocity_limit(&self) -> [f64; NJ] {
        std::array::from_fn(|i| self.joints[i].velocity)
    }

    /// MJCF for MuJoCo: nested bodies, hinge joints with limits and armature,
    /// one torque motor per joint (gear 1, unlimited: the actuator model applies
    /// saturation), visual-only geoms, and the end-effector site.
    pub fn to_mjcf(&self, opt: &MjcfOptions) -> String {
        let f = |v: &[f64]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(" ");
        let mut s = String::new();
        let _ = writeln!(s, "<mujoco model=\"{}\">", xml_escape(&self.name));
        let _ = writeln!(s, "  <compiler angle=\"radian\" inertiafromgeom=\"false\"/>");
        // energy on: MuJoCo 2.2 computes potential and kinetic energy only with this flag
        let _ = writeln!(
            s,
            "  <option timestep=\"{:?}\" gravity=\"{}\" integrator=\"Euler\"><flag energy=\"enable\"/></option>",
            opt.timestep,
            f(&opt.gravity)
        );
        let _ = writeln!(s, "  <default><geom contype=\"0\" conaffinity=\"0\" rgba=\"0.7 0.7 0.75 1\"/></default>");
        let _ = writeln!(s, "  <worldbody>");
        let _ = writeln!(s, "    <body name=\"{}\">", xml_escape(&self.base.name));
        write_geoms(&mut s, &self.base.visuals, 6);
        let mut depth = 6;
        for (i, (j, l)) in self.joints.iter().zip(&self.links).enumerate() {
            let ind = " ".repeat(depth);
            let _ = writeln!(
                s,
                "{ind}<body name=\"{}\" pos=\"{}\" quat=\"{}\">",
                xml_escape(&l.name),
                f(&j.origin.xyz),
                f(&j.origin.quat_wxyz())
            );
            let k = opt.mass_scale[i];
            let ine = l.body_frame_inertia();
            let _ = writeln!(
                s,
                "{ind}  <inertial pos=\"{}\" mass=\"{:?}\" fullinertia=\"{}\"/>",
                f(&l.com.xyz),
                l.mass * k,
                f(&ine.map(|v| v * k))
            );
            let _ = writeln!(
                s,
                "{ind}  <joint name=\"{}\" type=\"hinge\" axis=\"{}\" limited=\"{}\" range=\"{:?} {:?}\" armature=\"{:?}\" damping=\"0\"/>",
                xml_escape(&j.name),
                f(&j.axis),
                opt.joint_limits,
                j.lower,
                j.upper,
                opt.armature[i]
            );
            write_geoms(&mut s, &l.visuals, depth + 2);
            for (k, b) in opt.extra_bodies.iter().enumerate().filter(|(_, b)| b.link == i) {
                let tiny = 1e-6 * b.mass.max(1e-9);
                let _ = writeln!(
                    s,
                    "{ind}  <body name=\"unmodelled_{k}\" pos=\"{}\"><inertial pos=\"0 0 0\" mass=\"{:?}\" diaginertia=\"{tiny:?} {tiny:?} {tiny:?}\"/></body>",
                    f(&b.at),
                    b.mass
                );
            }
            if i == NJ - 1 {
                let _ = writeln!(
                    s,
                    "{ind}  <site name=\"{EE_SITE}\" pos=\"{}\" quat=\"{}\" size=\"0.01\"/>",
                    f(&self.tool.xyz),
                    f(&self.tool.quat_wxyz())
                );
                if let Some((mass, offset)) = opt.payload {
                    // a body at the tool point (tool orientation) holding a point mass at `offset`;
                    // a tiny isotropic inertia keeps MuJoCo's inertia checks satisfied
                    let tiny = 1e-6 * mass.max(1e-9);
                    let _ = writeln!(
                        s,
                        "{ind}  <body name=\"payload\" pos=\"{}\" quat=\"{}\"><inertial pos=\"{}\" mass=\"{:?}\" diaginertia=\"{tiny:?} {tiny:?} {tiny:?}\"/></body>",
                        f(&self.tool.xyz),
                        f(&self.tool.quat_wxyz()),
                        f(&offset),
                        mass
                    );
                }
            }
            depth += 2;
        }
        for d in (6..depth).step_by(2).rev() {
            let _ = writeln!(s, "{}</body>", " ".repeat(d));
        }
        let _ = writeln!(s, "    </body>");
        let _ = writeln!(s, "  </worldbody>");
        let _ = writeln!(s, "  <actuator>");
        for j in &self.joints {
            let n = xml_escape(&j.name);
            let _ = writeln!(s, "    <motor name=\"{n}\" joint=\"{n}\" gear=\"1\" ctrllimited=\"false\"/>");
        }
        let _ = writeln!(s, "  </actuator>");
        let _ = writeln!(s, "</mujoco>");
        s
    }
}

fn write_geoms(s: &mut String, visuals: &[Visual], depth: usize) {
    let ind = " ".repeat(depth);
    let f = |v: &[f64]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(" ");
    for v in visuals {
        let (kind, size) = match &v.shape {
            Shape::Box { size } => ("box", f(&size.map(|x| x / 2.0))),
            Shape::Cylinder { radius, length } => ("cylinder", f(&[*radius, length / 2.0])),
            Shape::Capsule { radius, length } => ("capsule", f(&[*radius, length / 2.0])),
            Shape::Sphere { radius } => ("sphere", f(&[*radius])),
        };
        let _ = writeln!(
            s,
            "{ind}<geom type=\"{kind}\" size=\"{size}\" pos=\"{}\" quat=\"{}\"/>",
            f(&v.origin.xyz),
            f(&v.origin.quat_wxyz())
        );
    }
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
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

/// `a` with the rigid body `b` (whose frame sits at `at` in `a`'s frame)
/// welded on: masses added, centre of mass and inertia about it combined
/// (parallel axes); `b`'s visuals move into `a`'s frame.
pub fn weld(a: &LinkSpec, b: &LinkSpec, at: &Pose) -> LinkSpec {
    use nalgebra::Vector3;
    let rot = |p: &Pose| UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]).to_rotation_matrix();
    let full = |s: &LinkSpec| {
        let [xx, yy, zz, xy, xz, yz] = s.body_frame_inertia();
        Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz)
    };
    let ra = rot(at);
    let ca = Vector3::from(a.com.xyz);
    let cb = Vector3::from(at.xyz) + ra * Vector3::from(b.com.xyz);
    let mut visuals = a.visuals.clone();
    visuals.extend(b.visuals.iter().map(|v| Visual { origin: compose(at, &v.origin), shape: v.shape.clone() }));
    if b.mass <= 0.0 {
        // a frame or a sensor without mass: only its shapes move over
        return LinkSpec { visuals, ..a.clone() };
    }
    let m = a.mass + b.mass;
    let c = (a.mass * ca + b.mass * cb) / m;
    let shift = |mass: f64, d: Vector3<f64>| mass * (Matrix3::identity() * d.dot(&d) - d * d.transpose());
    let ib = ra.matrix() * full(b) * ra.matrix().transpose();
    let i = full(a) + shift(a.mass, ca - c) + ib + shift(b.mass, cb - c);
    LinkSpec {
        name: a.name.clone(),
        mass: m,
        com: Pose { xyz: [c.x, c.y, c.z], rpy: [0.0; 3] },
        inertia: [i[(0, 0)], i[(1, 1)], i[(2, 2)], i[(0, 1)], i[(0, 2)], i[(1, 2)]],
        visuals,
    }
}
