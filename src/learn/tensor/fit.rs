//! Training of the functional tensor models: k-means centres per mode, width
//! initialisation, Adam on mini-batches of the squared error, early stopping
//! on the validation rows.

use super::*;

/// Centres of each mode's kernels (shared by the per-joint models of one fit):
/// k-means in 7-D for the kernels over the whole mode; for a kernel of one
/// joint ([`KernelShape::Joint`]) the `i`-th of that joint's `c` kernels sits
/// at the (i + ½)/c quantile of the joint's training values, its other
/// coordinates 0 (unused: its metric sees the one joint alone).
pub fn mode_centres(
    x: &[f64],
    ranks: [usize; 3],
    shape: KernelShape,
    iters: usize,
    seed: u64,
) -> Result<[Vec<f64>; 3], String> {
    let n = x.len() / NIN;
    let mut out: [Vec<f64>; 3] = Default::default();
    for (m, slot) in out.iter_mut().enumerate() {
        let full = (0..ranks[m]).filter(|&r| shape.joint_of(r, ranks[m]).is_none()).count();
        let mut kc = Vec::new();
        if full > 0 {
            let mut xm = Vec::with_capacity(n * D);
            for i in 0..n {
                xm.extend_from_slice(&x[i * NIN + m * D..i * NIN + (m + 1) * D]);
            }
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            rng.set_stream(100 + m as u64);
            kc = crate::learn::kmeans::kmeans(&xm, D, full, iters, &mut rng)?;
        }
        if full == ranks[m] {
            *slot = kc;
            continue;
        }
        if n == 0 {
            return Err("no training rows for the kernel centres".into());
        }
        let sorted: Vec<Vec<f64>> = (0..D)
            .map(|t| {
                let mut v: Vec<f64> = (0..n).map(|i| x[i * NIN + m * D + t]).collect();
                v.sort_by(f64::total_cmp);
                v
            })
            .collect();
        let mut next_full = 0;
        for r in 0..ranks[m] {
            let mut c = [0.0; D];
            match shape.joint_of(r, ranks[m]) {
                None => {
                    c.copy_from_slice(&kc[next_full * D..(next_full + 1) * D]);
                    next_full += 1;
                }
                Some(j) => {
                    let count = (0..ranks[m]).filter(|&s| shape.joint_of(s, ranks[m]) == Some(j)).count();
                    let i = (0..r).filter(|&s| shape.joint_of(s, ranks[m]) == Some(j)).count();
                    let q = (i as f64 + 0.5) / count as f64;
                    c[j] = sorted[j][((q * n as f64) as usize).min(n - 1)];
                }
            }
            slot.extend_from_slice(&c);
        }
    }
    Ok(out)
}

/// The starting diagonal of each kernel's metric L in mode `m`: 1 (identity),
/// or with [`WidthInit::Spread`] 1/s, s² the mean squared distance of the
/// rows to their nearest centre, in 7-D among the kernels over the whole mode
/// and along the joint among the kernels of one joint.
fn start_widths(x: &[f64], centres: &[f64], rank: usize, m: usize, p: &TensorParams) -> Vec<f64> {
    if p.width_init == WidthInit::Identity {
        return vec![1.0; rank];
    }
    let n = x.len() / NIN;
    let group = |r: usize| p.kernels.joint_of(r, rank);
    // one spread per group: None (the whole mode) and each joint
    let spread = |g: Option<usize>| -> f64 {
        let members: Vec<usize> = (0..rank).filter(|&r| group(r) == g).collect();
        let mut total = 0.0;
        for i in 0..n {
            let xm = &x[i * NIN + m * D..i * NIN + (m + 1) * D];
            let mut best = f64::INFINITY;
            for &r in &members {
                let c = &centres[r * D..(r + 1) * D];
                let d2: f64 = match g {
                    None => (0..D).map(|t| (xm[t] - c[t]).powi(2)).sum(),
                    Some(j) => (xm[j] - c[j]).powi(2),
                };
                best = best.min(d2);
            }
            total += best;
        }
        (total / n.max(1) as f64).max(1e-6)
    };
    let mut memo: Vec<(Option<usize>, f64)> = Vec::new();
    (0..rank)
        .map(|r| {
            let g = group(r);
            let s = match memo.iter().find(|e| e.0 == g) {
                Some(e) => e.1,
                None => {
                    let s = spread(g);
                    memo.push((g, s));
                    s
                }
            };
            1.0 / s.sqrt()
        })
        .collect()
}

/// Parameters a kernel of one joint leaves at zero: every entry of its L but
/// (j, j) (its centre's other coordinates get no gradient anyway).
fn fixed_zeros(lay: &Layout, ranks: [usize; 3], shape: KernelShape) -> Vec<usize> {
    let mut out = Vec::new();
    for m in 0..3 {
        for r in 0..ranks[m] {
            if let Some(j) = shape.joint_of(r, ranks[m]) {
                out.extend((0..DD).filter(|&e| e != j * D + j).map(|e| lay.l[m] + r * DD + e));
            }
        }
    }
    out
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
    for m in 0..3 {
        let rank = task.ranks[m];
        params[lay.mu[m]..lay.mu[m] + rank * D].copy_from_slice(&task.centres[m][..rank * D]);
        let diag = start_widths(&data.x, &task.centres[m], rank, m, p);
        for r in 0..rank {
            match p.kernels.joint_of(r, rank) {
                None => (0..D).for_each(|t| params[lay.l[m] + r * DD + t * D + t] = diag[r]),
                Some(j) => params[lay.l[m] + r * DD + j * D + j] = diag[r],
            }
        }
    }
    let zeros = fixed_zeros(&lay, task.ranks, p.kernels);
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
            for &i in &zeros {
                w.grad[i] = 0.0;
            }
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
