//! A thin, safe layer over Debian's libsvm 3.24 (`libsvm-dev`), the SVM
//! implementation the paper (and scikit-learn) uses. Only ε-SVR with a
//! Gaussian (RBF) kernel on dense inputs is exposed; the trained support
//! vectors and coefficients are copied out, so prediction and model files
//! are plain Rust. Together with `mujoco/`, this is the only module with
//! `unsafe` code. The declarations mirror `/usr/include/libsvm/svm.h`.

use std::ffi::{c_char, c_double, c_int, CStr};
use std::sync::Once;

#[repr(C)]
#[derive(Clone, Copy)]
struct SvmNode {
    index: c_int,
    value: c_double,
}

#[repr(C)]
struct SvmProblem {
    l: c_int,
    y: *mut c_double,
    x: *mut *mut SvmNode,
}

#[repr(C)]
struct SvmParameter {
    svm_type: c_int,
    kernel_type: c_int,
    degree: c_int,
    gamma: c_double,
    coef0: c_double,
    cache_size: c_double,
    eps: c_double,
    c: c_double,
    nr_weight: c_int,
    weight_label: *mut c_int,
    weight: *mut c_double,
    nu: c_double,
    p: c_double,
    shrinking: c_int,
    probability: c_int,
}

#[repr(C)]
struct SvmModel {
    param: SvmParameter,
    nr_class: c_int,
    l: c_int,
    sv: *mut *mut SvmNode,
    sv_coef: *mut *mut c_double,
    rho: *mut c_double,
    prob_a: *mut c_double,
    prob_b: *mut c_double,
    sv_indices: *mut c_int,
    label: *mut c_int,
    n_sv: *mut c_int,
    free_sv: c_int,
}

const EPSILON_SVR: c_int = 3;
const RBF: c_int = 2;

#[link(name = "svm")]
extern "C" {
    static libsvm_version: c_int;
    fn svm_train(prob: *const SvmProblem, param: *const SvmParameter) -> *mut SvmModel;
    fn svm_check_parameter(prob: *const SvmProblem, param: *const SvmParameter) -> *const c_char;
    fn svm_free_and_destroy_model(model: *mut *mut SvmModel);
    fn svm_set_print_string_function(f: Option<unsafe extern "C" fn(*const c_char)>);
}

unsafe extern "C" fn quiet(_: *const c_char) {}

static INIT: Once = Once::new();

/// libsvm's version number (324 for 3.24).
pub fn version() -> i32 {
    // SAFETY: reading an initialised global int of the library.
    unsafe { libsvm_version }
}

/// ε-SVR settings.
#[derive(Clone, Copy, Debug)]
pub struct SvrSettings {
    pub c: f64,
    pub epsilon: f64,
    pub gamma: f64,
    pub tolerance: f64,
    pub cache_mb: f64,
}

/// A trained ε-SVR: f(x) = Σ_i coef_i exp(−γ |x − sv_i|²) − rho.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainedSvr {
    pub dim: usize,
    /// n_sv × dim, row-major.
    pub sv: Vec<f64>,
    pub coef: Vec<f64>,
    pub rho: f64,
    pub gamma: f64,
}

/// Trains ε-SVR on the n × dim row-major `x` and targets `y`.
pub fn train_svr(x: &[f64], y: &[f64], dim: usize, s: &SvrSettings) -> Result<TrainedSvr, String> {
    INIT.call_once(|| {
        // SAFETY: sets libsvm's global print hook once, before any training.
        unsafe { svm_set_print_string_function(Some(quiet)) }
    });
    let n = y.len();
    if n == 0 || x.len() != n * dim {
        return Err(format!("expected {n} × {dim} inputs, got {} values", x.len()));
    }
    // dense rows, each ended by index −1
    let mut nodes: Vec<SvmNode> = Vec::with_capacity(n * (dim + 1));
    for i in 0..n {
        for k in 0..dim {
            nodes.push(SvmNode { index: k as c_int + 1, value: x[i * dim + k] });
        }
        nodes.push(SvmNode { index: -1, value: 0.0 });
    }
    let base = nodes.as_mut_ptr();
    // SAFETY: each row pointer stays inside `nodes`, which outlives training.
    let mut rows: Vec<*mut SvmNode> = (0..n).map(|i| unsafe { base.add(i * (dim + 1)) }).collect();
    let mut ys = y.to_vec();
    let prob = SvmProblem { l: n as c_int, y: ys.as_mut_ptr(), x: rows.as_mut_ptr() };
    let param = SvmParameter {
        svm_type: EPSILON_SVR,
        kernel_type: RBF,
        degree: 3,
        gamma: s.gamma,
        coef0: 0.0,
        cache_size: s.cache_mb,
        eps: s.tolerance,
        c: s.c,
        nr_weight: 0,
        weight_label: std::ptr::null_mut(),
        weight: std::ptr::null_mut(),
        nu: 0.5,
        p: s.epsilon,
        shrinking: 1,
        probability: 0,
    };
    // SAFETY: prob and param are valid for the calls; libsvm returns a static
    // message or null.
    let msg = unsafe { svm_check_parameter(&prob, &param) };
    if !msg.is_null() {
        // SAFETY: non-null, NUL-terminated static string.
        return Err(unsafe { CStr::from_ptr(msg) }.to_string_lossy().into_owned());
    }
    // SAFETY: as above; the model's SV pointers point into `nodes`, which we
    // read before freeing the model and before `nodes` is dropped.
    unsafe {
        let mut model = svm_train(&prob, &param);
        if model.is_null() {
            return Err("training failed".into());
        }
        let m = &*model;
        let l = m.l as usize;
        let coef = std::slice::from_raw_parts(*m.sv_coef, l).to_vec();
        let rho = *m.rho;
        let mut sv = vec![0.0; l * dim];
        for i in 0..l {
            let mut p = *m.sv.add(i);
            while (*p).index != -1 {
                let k = (*p).index as usize - 1;
                if k < dim {
                    sv[i * dim + k] = (*p).value;
                }
                p = p.add(1);
            }
        }
        svm_free_and_destroy_model(&mut model);
        drop(rows);
        drop(nodes);
        Ok(TrainedSvr { dim, sv, coef, rho, gamma: s.gamma })
    }
}

impl TrainedSvr {
    #[inline]
    pub fn predict(&self, x: &[f64]) -> f64 {
        let mut acc = 0.0;
        for (c, sv) in self.coef.iter().zip(self.sv.chunks_exact(self.dim)) {
            let d2: f64 = sv.iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum();
            acc += c * (-self.gamma * d2).exp();
        }
        acc - self.rho
    }
}
