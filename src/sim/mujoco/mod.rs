//! A thin, safe layer over Debian's MuJoCo 2.2.2 (`libmujoco-dev`).
//!
//! This module holds the crate's MuJoCo `unsafe` code (the other FFI layer is
//! `libsvm/`, and `learn/linalg.rs` makes one checked GEMM call).
//! - [`Model`] owns an `mjModel` and frees it on drop; [`Data`] owns an
//!   `mjData` and keeps its model alive through an `Arc`.
//! - Every array is exposed as a slice whose length comes from the model
//!   (`nq`, `nv`, `nu`, ...), so indexing is bounds-checked in Rust.
//! - [`init`] (called by every constructor) installs our own error and warning
//!   handlers: MuJoCo's default error handler prints "Press Enter to exit",
//!   waits on stdin and writes `MUJOCO_LOG.TXT` into the working directory.
//!   Our error handler cannot unwind (a Rust panic must not cross libmujoco),
//!   so it prints the message and exits with code 2; warnings are counted and
//!   kept for the caller, who also checks `mjData.warning` after each step
//!   (MuJoCo 2.2 has no `mjDSBL_AUTORESET`: a bad acceleration silently resets
//!   the simulation, which [`Data::bad_state_warnings`] detects).
//!
//! One shared [`Model`] with one [`Data`] per thread is safe: MuJoCo only reads
//! the model during simulation.
//!
//! The raw bindings in `sys.rs` are generated once by `regenerate.sh`.

#[allow(non_camel_case_types, non_snake_case, non_upper_case_globals, dead_code, unused_imports, clippy::all)]
mod sys;

use std::ffi::{c_char, c_int, CStr, CString};
use std::ptr::NonNull;
use std::sync::{Arc, Mutex, Once};

/// The MuJoCo version this layer was written and generated for (`mj_version()`).
pub const EXPECTED_VERSION: i32 = 222;

/// Errors from the MuJoCo layer.
#[derive(Debug, thiserror::Error)]
pub enum MujocoError {
    #[error(
        "MuJoCo library version {got} found, harness needs {expected} (Debian 12: apt-get install -y libmujoco-dev)"
    )]
    Version { expected: i32, got: i32 },
    #[error("MuJoCo rejected the model: {0}")]
    Load(String),
    #[error("MuJoCo could not allocate simulation data for the model")]
    Alloc,
    #[error("the model has no {kind} named '{name}'")]
    NoSuchName { kind: &'static str, name: String },
    #[error("buffer for {what} has length {got}, expected {expected}")]
    BufferSize { what: &'static str, expected: usize, got: usize },
}

static INIT: Once = Once::new();
/// Serialises model loading: the XML loader swaps MuJoCo's global handlers.
static LOAD_LOCK: Mutex<()> = Mutex::new(());
/// The last warning MuJoCo reported through `mju_user_warning`.
static LAST_WARNING: Mutex<Option<String>> = Mutex::new(None);

unsafe extern "C" fn on_error(msg: *const c_char) {
    // SAFETY: MuJoCo passes a NUL-terminated message (or null, handled).
    let text = if msg.is_null() {
        String::from("(no message)")
    } else {
        unsafe { CStr::from_ptr(msg) }.to_string_lossy().into_owned()
    };
    // MuJoCo's C code continues after the handler returns, which is undefined
    // behaviour for a fatal error; we cannot unwind, so we exit.
    eprintln!("error: MuJoCo fatal error: {text}");
    std::process::exit(2);
}

unsafe extern "C" fn on_warning(msg: *const c_char) {
    if msg.is_null() {
        return;
    }
    // SAFETY: MuJoCo passes a NUL-terminated message.
    let text = unsafe { CStr::from_ptr(msg) }.to_string_lossy().into_owned();
    if let Ok(mut w) = LAST_WARNING.lock() {
        *w = Some(text);
    }
}

/// Installs the error/warning handlers once and checks the library version.
pub fn init() -> Result<(), MujocoError> {
    INIT.call_once(|| {
        // SAFETY: writing the two global handler pointers before any other
        // MuJoCo call of ours; `Once` makes this happen exactly once.
        unsafe {
            sys::mju_user_error = Some(on_error);
            sys::mju_user_warning = Some(on_warning);
        }
    });
    let got = version();
    if got != EXPECTED_VERSION {
        return Err(MujocoError::Version { expected: EXPECTED_VERSION, got });
    }
    Ok(())
}

/// `mj_version()` of the linked library (222 for MuJoCo 2.2.2).
pub fn version() -> i32 {
    // SAFETY: pure function without arguments.
    unsafe { sys::mj_version() }
}

/// `mj_versionString()` of the linked library, e.g. "2.2.2".
pub fn version_string() -> String {
    // SAFETY: returns a pointer to a static NUL-terminated string.
    unsafe { CStr::from_ptr(sys::mj_versionString()) }.to_string_lossy().into_owned()
}

/// Takes the last warning MuJoCo printed through its warning handler.
pub fn take_last_warning() -> Option<String> {
    LAST_WARNING.lock().ok().and_then(|mut w| w.take())
}

/// Object kinds for [`Model::name_to_id`].
#[derive(Clone, Copy, Debug)]
pub enum ObjKind {
    Body,
    Joint,
    Site,
}

impl ObjKind {
    fn raw(self) -> c_int {
        (match self {
            ObjKind::Body => sys::mjtObj__mjOBJ_BODY,
            ObjKind::Joint => sys::mjtObj__mjOBJ_JOINT,
            ObjKind::Site => sys::mjtObj__mjOBJ_SITE,
        }) as c_int
    }
    fn name(self) -> &'static str {
        match self {
            ObjKind::Body => "body",
            ObjKind::Joint => "joint",
            ObjKind::Site => "site",
        }
    }
}

/// An owned, compiled MuJoCo model.
pub struct Model {
    ptr: NonNull<sys::mjModel>,
}

// SAFETY: after loading, MuJoCo only reads the model during simulation; we
// hand out `&mut` access only through `&mut self`.
unsafe impl Send for Model {}
// SAFETY: see above; concurrent `mj_step` calls with distinct `mjData` on one
// model are supported by MuJoCo.
unsafe impl Sync for Model {}

impl Model {
    /// Compiles a model from MJCF text (through a heap-allocated in-memory VFS).
    pub fn from_xml_str(xml: &str) -> Result<Model, MujocoError> {
        init()?;
        let _guard = LOAD_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        const NAME: &str = "model.xml";
        let bytes = xml.as_bytes();
        let size = c_int::try_from(bytes.len()).map_err(|_| MujocoError::Load("model text larger than 2 GB".into()))?;
        let cname = CString::new(NAME).expect("static name has no NUL");
        // mjVFS is about 2 MB: allocate it zeroed on the heap, never on the stack.
        let layout = std::alloc::Layout::new::<sys::mjVFS>();
        // SAFETY: layout is non-zero-sized; null is checked.
        let vfs = unsafe { std::alloc::alloc_zeroed(layout) } as *mut sys::mjVFS;
        if vfs.is_null() {
            std::alloc::handle_alloc_error(layout);
        }
        let mut err = vec![0 as c_char; 1024];
        // SAFETY: vfs points to a zeroed mjVFS; MuJoCo fills it and allocates the
        // file buffer, whose size we passed, so the copy stays in bounds. The
        // error buffer has the length we pass. mj_deleteVFS frees MuJoCo's
        // buffers before we free the struct itself.
        let model = unsafe {
            sys::mj_defaultVFS(vfs);
            let rc = sys::mj_makeEmptyFileVFS(vfs, cname.as_ptr(), size);
            let result = if rc != 0 {
                Err(MujocoError::Load(format!("could not create the in-memory model file (code {rc})")))
            } else {
                let idx = sys::mj_findFileVFS(vfs, cname.as_ptr());
                if idx < 0 {
                    Err(MujocoError::Load("in-memory model file not found".into()))
                } else {
                    let dst = (*vfs).filedata[idx as usize] as *mut u8;
                    std::ptr::copy_nonoverlapping(bytes.as_ptr(), dst, bytes.len());
                    Ok(sys::mj_loadXML(cname.as_ptr(), vfs, err.as_mut_ptr(), err.len() as c_int))
                }
            };
            sys::mj_deleteVFS(vfs);
            std::alloc::dealloc(vfs as *mut u8, layout);
            result?
        };
        match NonNull::new(model) {
            Some(ptr) => Ok(Model { ptr }),
            None => {
                // SAFETY: MuJoCo NUL-terminates the error buffer.
                let msg = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy().trim().to_string();
                Err(MujocoError::Load(if msg.is_empty() { "unknown error".into() } else { msg }))
            }
        }
    }

    fn raw(&self) -> &sys::mjModel {
        // SAFETY: ptr is a valid model for the lifetime of self.
        unsafe { self.ptr.as_ref() }
    }

    fn raw_mut(&mut self) -> &mut sys::mjModel {
        // SAFETY: ptr is valid and we have exclusive access.
        unsafe { self.ptr.as_mut() }
    }

    pub fn nq(&self) -> usize {
        self.raw().nq as usize
    }
    pub fn nv(&self) -> usize {
        self.raw().nv as usize
    }
    pub fn nu(&self) -> usize {
        self.raw().nu as usize
    }
    pub fn nbody(&self) -> usize {
        self.raw().nbody as usize
    }
    pub fn nsite(&self) -> usize {
        self.raw().nsite as usize
    }
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }
    pub fn gravity(&self) -> [f64; 3] {
        self.raw().opt.gravity
    }
    pub fn set_gravity(&mut self, g: [f64; 3]) {
        self.raw_mut().opt.gravity = g;
    }
    /// Body masses (nbody), kg.
    pub fn body_mass(&self) -> &[f64] {
        // SAFETY: body_mass has nbody entries.
        unsafe { std::slice::from_raw_parts(self.raw().body_mass, self.nbody()) }
    }
    /// Joint ranges (nq × 2 for hinge joints), rad.
    pub fn jnt_range(&self) -> &[f64] {
        // SAFETY: jnt_range has njnt*2 entries; for hinge-only models njnt == nq.
        unsafe { std::slice::from_raw_parts(self.raw().jnt_range, 2 * self.raw().njnt as usize) }
    }
    /// Reflected rotor inertia per dof (nv), kg m².
    pub fn dof_armature(&self) -> &[f64] {
        // SAFETY: dof_armature has nv entries.
        unsafe { std::slice::from_raw_parts(self.raw().dof_armature, self.nv()) }
    }

    /// Looks up an object id by name.
    pub fn name_to_id(&self, kind: ObjKind, name: &str) -> Result<usize, MujocoError> {
        let missing = || MujocoError::NoSuchName { kind: kind.name(), name: name.to_string() };
        let cname = CString::new(name).map_err(|_| missing())?;
        // SAFETY: valid model and NUL-terminated name.
        let id = unsafe { sys::mj_name2id(self.ptr.as_ptr(), kind.raw(), cname.as_ptr()) };
        if id < 0 {
            Err(missing())
        } else {
            Ok(id as usize)
        }
    }
}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: we own the model; every Data holds an Arc<Model>, so none outlives it.
        unsafe { sys::mj_deleteModel(self.ptr.as_ptr()) }
    }
}

/// Owned simulation state for one [`Model`].
pub struct Data {
    ptr: NonNull<sys::mjData>,
    model: Arc<Model>,
}

// SAFETY: mjData is plain memory owned by this value; moving it to another
// thread is fine (it is not Sync: we never share it).
unsafe impl Send for Data {}

macro_rules! slice_getters {
    ($( $get:ident, $get_mut:ident, $field:ident, $len:ident ;)*) => {
        $(
            pub fn $get(&self) -> &[f64] {
                let n = self.model.$len();
                // SAFETY: MuJoCo allocates this array with the model's size.
                unsafe { std::slice::from_raw_parts(self.raw().$field, n) }
            }
            pub fn $get_mut(&mut self) -> &mut [f64] {
                let n = self.model.$len();
                // SAFETY: as above, and we have exclusive access.
                unsafe { std::slice::from_raw_parts_mut(self.raw().$field, n) }
            }
        )*
    };
}

impl Data {
    /// Allocates data for `model` (`mj_makeData`).
    pub fn new(model: Arc<Model>) -> Result<Data, MujocoError> {
        init()?;
        // SAFETY: valid model pointer.
        let ptr = unsafe { sys::mj_makeData(model.ptr.as_ptr()) };
        let ptr = NonNull::new(ptr).ok_or(MujocoError::Alloc)?;
        Ok(Data { ptr, model })
    }

    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }

    fn raw(&self) -> &sys::mjData {
        // SAFETY: ptr is valid for the lifetime of self.
        unsafe { self.ptr.as_ref() }
    }

    fn mptr(&self) -> *const sys::mjModel {
        self.model.ptr.as_ptr()
    }

    slice_getters! {
        qpos, qpos_mut, qpos, nq;
        qvel, qvel_mut, qvel, nv;
        qacc, qacc_mut, qacc, nv;
        ctrl, ctrl_mut, ctrl, nu;
        qfrc_applied, qfrc_applied_mut, qfrc_applied, nv;
        qfrc_inverse, qfrc_inverse_mut, qfrc_inverse, nv;
        qfrc_bias, qfrc_bias_mut, qfrc_bias, nv;
        qfrc_passive, qfrc_passive_mut, qfrc_passive, nv;
    }

    pub fn time(&self) -> f64 {
        self.raw().time
    }
    pub fn set_time(&mut self, t: f64) {
        // SAFETY: exclusive access to plain data.
        unsafe { self.ptr.as_mut() }.time = t;
    }

    /// `mj_resetData`: zero state, default pose, time 0, warnings cleared.
    pub fn reset(&mut self) {
        // SAFETY: valid model and data of that model.
        unsafe { sys::mj_resetData(self.mptr(), self.ptr.as_ptr()) }
    }
    /// `mj_step`: one full forward-dynamics step and integration.
    pub fn step(&mut self) {
        // SAFETY: valid model and data of that model.
        unsafe { sys::mj_step(self.mptr(), self.ptr.as_ptr()) }
    }
    /// `mj_step1`: the position- and velocity-dependent part of a step (mass
    /// matrix, bias and passive forces); set controls and forces, then [`Data::step2`].
    pub fn step1(&mut self) {
        // SAFETY: valid model and data of that model.
        unsafe { sys::mj_step1(self.mptr(), self.ptr.as_ptr()) }
    }
    /// `mj_step2`: actuation, acceleration, constraints and integration after [`Data::step1`].
    pub fn step2(&mut self) {
        // SAFETY: valid model and data of that model, after mj_step1.
        unsafe { sys::mj_step2(self.mptr(), self.ptr.as_ptr()) }
    }
    /// `mj_forward`: forward dynamics without integration.
    pub fn forward(&mut self) {
        // SAFETY: valid model and data of that model.
        unsafe { sys::mj_forward(self.mptr(), self.ptr.as_ptr()) }
    }
    /// `mj_inverse`: generalised force for the current qpos, qvel, qacc into `qfrc_inverse`.
    pub fn inverse(&mut self) {
        // SAFETY: valid model and data of that model.
        unsafe { sys::mj_inverse(self.mptr(), self.ptr.as_ptr()) }
    }
    /// Forward kinematics and centre-of-mass quantities (`mj_kinematics` + `mj_comPos`).
    pub fn kinematics(&mut self) {
        // SAFETY: valid model and data of that model.
        unsafe {
            sys::mj_kinematics(self.mptr(), self.ptr.as_ptr());
            sys::mj_comPos(self.mptr(), self.ptr.as_ptr());
        }
    }

    /// Potential and kinetic energy (J) of the current state: the potential
    /// of gravity, `-sum_b m_b g . x_b` over the bodies' centres of mass (the
    /// models harness builds have no springs), and `qd' M qd / 2`, as MuJoCo's
    /// `mj_energyPos` / `mj_energyVel` define them. Computed here because
    /// MuJoCo 2.2 computes them only for a model that enables `energy`, and
    /// then at every step.
    pub fn energy(&mut self) -> [f64; 2] {
        self.forward();
        let m = &self.model;
        let (nb, nv) = (m.nbody(), m.nv());
        let g = m.gravity();
        // SAFETY: xipos has nbody*3 entries, filled by mj_forward.
        let xipos = unsafe { std::slice::from_raw_parts(self.raw().xipos, 3 * nb) };
        let potential: f64 =
            -(0..nb).map(|b| m.body_mass()[b] * (0..3).map(|k| g[k] * xipos[3 * b + k]).sum::<f64>()).sum::<f64>();
        let mut mass = vec![0.0; nv * nv];
        self.full_mass_matrix(&mut mass).expect("an nv x nv buffer");
        let qd = self.qvel();
        let kinetic =
            0.5 * (0..nv).map(|i| qd[i] * (0..nv).map(|j| mass[i * nv + j] * qd[j]).sum::<f64>()).sum::<f64>();
        [potential, kinetic]
    }

    /// World position of a site (after kinematics), m.
    pub fn site_xpos(&self, site: usize) -> [f64; 3] {
        assert!(site < self.model.nsite(), "site id out of range");
        // SAFETY: site_xpos has nsite*3 entries and site < nsite.
        let s = unsafe { std::slice::from_raw_parts(self.raw().site_xpos.add(3 * site), 3) };
        [s[0], s[1], s[2]]
    }
    /// World orientation of a site as a row-major 3×3 matrix.
    pub fn site_xmat(&self, site: usize) -> [f64; 9] {
        assert!(site < self.model.nsite(), "site id out of range");
        // SAFETY: site_xmat has nsite*9 entries and site < nsite.
        let s = unsafe { std::slice::from_raw_parts(self.raw().site_xmat.add(9 * site), 9) };
        let mut m = [0.0; 9];
        m.copy_from_slice(s);
        m
    }
    /// World position of a body frame, m.
    pub fn xpos(&self, body: usize) -> [f64; 3] {
        assert!(body < self.model.nbody(), "body id out of range");
        // SAFETY: xpos has nbody*3 entries and body < nbody.
        let s = unsafe { std::slice::from_raw_parts(self.raw().xpos.add(3 * body), 3) };
        [s[0], s[1], s[2]]
    }
    /// World orientation of a body frame as a quaternion (w, x, y, z).
    pub fn xquat(&self, body: usize) -> [f64; 4] {
        assert!(body < self.model.nbody(), "body id out of range");
        // SAFETY: xquat has nbody*4 entries and body < nbody.
        let s = unsafe { std::slice::from_raw_parts(self.raw().xquat.add(4 * body), 4) };
        [s[0], s[1], s[2], s[3]]
    }

    /// Translational and rotational site Jacobians (each 3 × nv, row-major).
    pub fn jac_site(&self, site: usize, jacp: &mut [f64], jacr: &mut [f64]) -> Result<(), MujocoError> {
        let n = 3 * self.model.nv();
        for (what, b) in [("jacp", &*jacp), ("jacr", &*jacr)] {
            if b.len() != n {
                return Err(MujocoError::BufferSize { what, expected: n, got: b.len() });
            }
        }
        assert!(site < self.model.nsite(), "site id out of range");
        // SAFETY: both buffers hold 3*nv values; site < nsite.
        unsafe { sys::mj_jacSite(self.mptr(), self.ptr.as_ptr(), jacp.as_mut_ptr(), jacr.as_mut_ptr(), site as c_int) }
        Ok(())
    }

    /// Dense joint-space inertia matrix (nv × nv, row-major) of the last forward pass.
    pub fn full_mass_matrix(&self, out: &mut [f64]) -> Result<(), MujocoError> {
        let n = self.model.nv() * self.model.nv();
        if out.len() != n {
            return Err(MujocoError::BufferSize { what: "mass matrix", expected: n, got: out.len() });
        }
        // SAFETY: out holds nv*nv values; qM is the model-sized sparse matrix.
        unsafe { sys::mj_fullM(self.mptr(), out.as_mut_ptr(), self.raw().qM) }
        Ok(())
    }

    /// Sum of the counters of MuJoCo's bad-state warnings (bad qpos, qvel, qacc).
    /// MuJoCo 2.2 resets the simulation when it raises one, so any increase
    /// means the run must not be scored.
    pub fn bad_state_warnings(&self) -> i64 {
        let w = &self.raw().warning;
        [sys::mjtWarning__mjWARN_BADQPOS, sys::mjtWarning__mjWARN_BADQVEL, sys::mjtWarning__mjWARN_BADQACC]
            .iter()
            .map(|&k| w[k as usize].number as i64)
            .sum()
    }
}

impl Drop for Data {
    fn drop(&mut self) {
        // SAFETY: we own the data.
        unsafe { sys::mj_deleteData(self.ptr.as_ptr()) }
    }
}
