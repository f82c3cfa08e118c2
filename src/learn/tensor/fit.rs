//! Training of the functional tensor models: k-means centres per mode, width
//! initialisation, Adam on mini-batches of the squared error, early stopping
//! on the validation rows.

use super::*;

/// k-means centres of each mode (shared by the per-joint models of one fit).
pub fn mode_centres(x: &[f64], ranks: [usize; 3], iters: usize, seed: u64) -> Result<[Vec<f64>; 3], String> {
    let n = x.len() / NIN;
    let mut out: [Vec<f64>; 3] = Default::default();
    for (m, slot) in out.iter_mut().enumerate() {
        let mut xm = Vec::with_capacity(n * D);
        for i in 0..n {
            xm.extend_from_slice(&x[i * NIN + m * D..i * NIN + (m + 1) * D]);
        }
        if ranks[m] == 0 {
            continue;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(100 + m as u64);
        *slot = crate::learn::kmeans::kmeans(&xm, D, ranks[m], iters, &mut rng)?;
    }
    Ok(out)
}

/// Mean squared distance of each mode's points to their nearest centre.
fn mode_spread(x: &[f64], centres: &[Vec<f64>; 3]) -> [f64; 3] {
    let n = x.len() / NIN;
    std::array::from_fn(|m| {
        let c = &centres[m];
        let k = c.len() / D;
        if k == 0 {
            return 1.0;
        }
        let mut total = 0.0;
        for i in 0..n {
            let xm = &x[i * NIN + m * D..i * NIN + (m + 1) * D];
            let mut best = f64::INFINITY;
            for r in 0..k {
                let d2: f64 = (0..D).map(|t| (xm[t] - c[r * D + t]).powi(2)).sum();
                best = best.min(d2);
            }
            total += best;
        }
        (total / n.max(1) as f64).max(1e-6)
    })
}

/// What to fit: which standardised target columns are the outputs.
pub struct TensorTask<'a> {
    pub core: Core,
    pub params: &'a TensorParams,
    pub ranks: [usize; 3],
    pub linear: [bool; 3],
    pub core_l2: f64,
    pub outputs: &'a [usize],
    pub centres: &'a [Vec<f64>; 3],
    pub seed: u64,
    pub model_name: &'static str,
}

/// Fits one tensor model on `data` for the target columns `task.outputs`.
pub fn fit(task: &TensorTask, data: &FitData, progress: Option<ProgressFn>) -> Result<TensorModel, FitError> {
    let p = task.params;
    let no = task.outputs.len();
    let n = data.n();
    if n == 0 {
        return Err(FitError::Data { model: task.model_name, msg: "no training rows".into() });
    }
    let lay = layout(task.core, task.ranks, task.linear, no);
    let mut params = vec![0.0; lay.len];
    let spread = mode_spread(&data.x, task.centres);
    for m in 0..3 {
        params[lay.mu[m]..lay.mu[m] + task.ranks[m] * D].copy_from_slice(&task.centres[m][..task.ranks[m] * D]);
        let diag = match p.width_init {
            WidthInit::Identity => 1.0,
            WidthInit::Spread => 1.0 / spread[m].sqrt(),
        };
        for r in 0..task.ranks[m] {
            for t in 0..D {
                params[lay.l[m] + r * DD + t * D + t] = diag;
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(task.seed);
    let normal = Normal::new(0.0, p.core_init_std).expect("checked std");
    for v in &mut params[lay.core..] {
        *v = normal.sample(&mut rng);
    }
    let mut model = TensorModel {
        core: task.core,
        ranks: task.ranks,
        linear: task.linear,
        n_out: no,
        params,
        core32: Vec::new(),
        kern_soa: Vec::new(),
    };
    // targets of the chosen outputs
    let pick = |y: &[f64], rows: usize| -> Vec<f64> {
        let mut out = Vec::with_capacity(rows * no);
        for i in 0..rows {
            for &j in task.outputs {
                out.push(y[i * NJ + j]);
            }
        }
        out
    };
    let y = pick(&data.y, n);
    let yv = pick(&data.yv, data.nv());
    let bs = p.batch_size.min(n);
    let mut w = Work::new(&model, bs);
    let mut xb = vec![0.0; bs * NIN];
    let mut yb = vec![0.0; bs * no];
    let mut adam = Adam::new(model.params.len(), p.learning_rate);
    let mut order: Vec<usize> = (0..n).collect();
    let mut stop = EarlyStop::new(&model.params, p.patience);
    let mut pred_v = vec![0.0; yv.len()];
    let mut drops = 0;
    for epoch in 1..=p.max_epochs {
        order.shuffle(&mut rng);
        let mut loss_sum = 0.0;
        for chunk in order.chunks(bs) {
            let b = chunk.len();
            for (k, &i) in chunk.iter().enumerate() {
                xb[k * NIN..(k + 1) * NIN].copy_from_slice(&data.x[i * NIN..(i + 1) * NIN]);
                yb[k * no..(k + 1) * no].copy_from_slice(&y[i * no..(i + 1) * no]);
            }
            model.forward(&lay, &xb, b, &mut w);
            let scale = 2.0 / (b * no) as f64;
            for k in 0..b * no {
                let d = w.phi[k] - yb[k];
                loss_sum += d * d;
                w.e[k] = scale * d;
            }
            model.backward(&lay, &xb, b, &mut w);
            if task.core_l2 > 0.0 {
                let c = 2.0 * task.core_l2;
                for (gv, pv) in w.grad[lay.core..].iter_mut().zip(&model.params[lay.core..]) {
                    *gv += c * pv;
                }
            }
            adam.step(&mut model.params, &w.grad);
        }
        let loss = loss_sum / (n * no) as f64;
        if !loss.is_finite() || model.params.iter().any(|v| !v.is_finite()) {
            return Err(FitError::NonFinite { model: task.model_name, epoch });
        }
        // validation nMSE (targets standardised on the training rows: variance 1)
        let val = if yv.is_empty() {
            loss
        } else {
            model.predict_rows(&data.xv, &mut pred_v);
            mse(&pred_v, &yv)
        };
        let done = stop.update(val, &model.params);
        if let Some(f) = progress {
            f(&Progress {
                model: task.model_name,
                joint: if no == 1 { Some(task.outputs[0]) } else { None },
                epoch,
                max_epochs: p.max_epochs,
                loss,
                val_nmse: 100.0 * val,
            });
        }
        if done {
            if drops == p.lr_drops {
                break;
            }
            drops += 1;
            stop.restart(&mut model.params);
            adam.lr *= 0.5;
        }
    }
    model.params = stop.into_best();
    Ok(model.with_inference_copy())
}
