//! Seeded k-means (k-means++ initialisation, Lloyd iterations).

use rand::Rng;

/// Clusters the n × d row-major `x` into k centres (k × d, row-major).
/// With k ≥ n every point is its own centre (remaining centres are copies).
/// No points, k = 0 or d = 0 is an error.
pub fn kmeans<R: Rng>(x: &[f64], d: usize, k: usize, max_iter: usize, rng: &mut R) -> Result<Vec<f64>, String> {
    if d == 0 || k == 0 || x.len() < d {
        return Err(format!("k-means needs points, k > 0 and d > 0 (got {} values, d = {d}, k = {k})", x.len()));
    }
    let n = x.len() / d;
    let row = |i: usize| &x[i * d..(i + 1) * d];
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>();
    let mut c = Vec::with_capacity(k * d);
    // k-means++
    let first = rng.random_range(0..n);
    c.extend_from_slice(row(first));
    let mut best: Vec<f64> = (0..n).map(|i| dist2(row(i), row(first))).collect();
    for _ in 1..k {
        let total: f64 = best.iter().sum();
        let pick = if total <= 0.0 {
            rng.random_range(0..n)
        } else {
            let mut t = rng.random::<f64>() * total;
            let mut p = n - 1;
            for (i, &b) in best.iter().enumerate() {
                if t < b {
                    p = i;
                    break;
                }
                t -= b;
            }
            p
        };
        let start = c.len();
        c.extend_from_slice(row(pick));
        for i in 0..n {
            let dd = dist2(row(i), &c[start..start + d]);
            if dd < best[i] {
                best[i] = dd;
            }
        }
    }
    // Lloyd
    let mut assign = vec![usize::MAX; n];
    let mut sums = vec![0.0; k * d];
    let mut counts = vec![0usize; k];
    for _ in 0..max_iter {
        let mut changed = false;
        for i in 0..n {
            let xi = row(i);
            let mut bj = 0;
            let mut bd = f64::INFINITY;
            for j in 0..k {
                let dd = dist2(xi, &c[j * d..(j + 1) * d]);
                if dd < bd {
                    bd = dd;
                    bj = j;
                }
            }
            if assign[i] != bj {
                assign[i] = bj;
                changed = true;
            }
        }
        if !changed {
            break;
        }
        sums.iter_mut().for_each(|s| *s = 0.0);
        counts.iter_mut().for_each(|s| *s = 0);
        for i in 0..n {
            let a = assign[i];
            counts[a] += 1;
            for (s, v) in sums[a * d..(a + 1) * d].iter_mut().zip(row(i)) {
                *s += v;
            }
        }
        for j in 0..k {
            if counts[j] > 0 {
                for t in 0..d {
                    c[j * d + t] = sums[j * d + t] / counts[j] as f64;
                }
            }
        }
    }
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    #[test]
    fn finds_separated_clusters() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut x = Vec::new();
        for c in [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]] {
            for i in 0..50 {
                x.push(c[0] + (i as f64 * 0.37).sin());
                x.push(c[1] + (i as f64 * 0.73).cos());
            }
        }
        assert!(kmeans(&[], 2, 3, 100, &mut rng).is_err());
        assert!(kmeans(&x, 2, 0, 100, &mut rng).is_err());
        let mut c = kmeans(&x, 2, 3, 100, &mut rng).unwrap();
        let mut cs: Vec<[f64; 2]> = c.chunks(2).map(|p| [p[0].round(), p[1].round()]).collect();
        cs.sort_by(|a, b| a.partial_cmp(b).unwrap());
        assert_eq!(cs, vec![[0.0, 0.0], [0.0, 10.0], [10.0, 0.0]]);
        c.clear();
    }
}
