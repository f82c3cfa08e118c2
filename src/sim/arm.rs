//! Robot description: a serial arm with [`NJ`] revolute joints as flat
//! arrays ([`SerialArm`], read from a URDF by [`crate::sim::urdf`]), and the
//! MJCF text that MuJoCo compiles.

use std::fmt::Write as _;
use std::path::PathBuf;

use nalgebra::{Matrix3, UnitQuaternion};
use serde::Serialize;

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
    pub extra_bodies: Vec<UnmodelledBody>,
}

/// A point mass rigidly on a link, in the true plant only.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct UnmodelledBody {
    /// Index of the moving link (0 = the first joint's child).
    pub link: usize,
    /// kg
    pub mass: f64,
    /// Position in the link frame, m.
    pub at: [f64; 3],
}

/// Name of the end-effector site in the generated MJCF.
pub const EE_SITE: &str = "end_effector";

/// `b` placed in the frame `a`.
pub fn compose(a: &Pose, b: &Pose) -> Pose {
    let qa = UnitQuaternion::from_euler_angles(a.rpy[0], a.rpy[1], a.rpy[2]);
    let qb = UnitQuaternion::from_euler_angles(b.rpy[0], b.rpy[1], b.rpy[2]);
    let p = nalgebra::Vector3::from(a.xyz) + qa * nalgebra::Vector3::from(b.xyz);
    let (r, pi, y) = (qa * qb).euler_angles();
    Pose { xyz: [p.x, p.y, p.z], rpy: [r, pi, y] }
}

impl SerialArm {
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
    /// saturation), and the end-effector site. No geoms: nothing in the
    /// simulation touches anything (the recording draws the URDF's visuals
    /// itself), and MuJoCo would place each one at every kinematics pass.
    pub fn to_mjcf(&self, opt: &MjcfOptions) -> String {
        let f = |v: &[f64]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(" ");
        let mut s = String::new();
        let _ = writeln!(s, "<mujoco model=\"{}\">", xml_escape(&self.name));
        let _ = writeln!(s, "  <compiler angle=\"radian\" inertiafromgeom=\"false\"/>");
        // contact off: there are no geoms, and MuJoCo 2.2 otherwise runs its
        // broad phase over the bodies every step. Energy is computed on
        // demand (Data::energy) rather than at every step.
        let _ = writeln!(
            s,
            "  <option timestep=\"{:?}\" gravity=\"{}\" integrator=\"Euler\"><flag contact=\"disable\"/></option>",
            opt.timestep,
            f(&opt.gravity)
        );
        let _ = writeln!(s, "  <worldbody>");
        let _ = writeln!(s, "    <body name=\"{}\">", xml_escape(&self.base.name));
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

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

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
