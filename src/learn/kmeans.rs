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
        let pick = plus_plus_pick(&best, rng);
        let start = c.len();
        c.extend_from_slice(row(pick));
        let centre = &c[start..start + d];
        let mut i = 0;
        while i + 4 <= n {
            let dd = dist2_4(centre, std::array::from_fn(|r| row(i + r)));
            for (r, &v) in dd.iter().enumerate() {
                if v < best[i + r] {
                    best[i + r] = v;
                }
            }
            i += 4;
        }
        for i in i..n {
            let dd = dist2(row(i), centre);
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
            let mut j = 0;
            while j + 4 <= k {
                let dd = dist2_4(xi, std::array::from_fn(|r| &c[(j + r) * d..(j + r + 1) * d]));
                for (r, &v) in dd.iter().enumerate() {
                    if v < bd {
                        bd = v;
                        bj = j + r;
                    }
                }
                j += 4;
            }
            for j in j..k {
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

/// The next k-means++ centre: a point drawn with probability proportional to
/// its squared distance `best` to the nearest centre so far (uniformly when
/// every point sits on a centre).
fn plus_plus_pick<R: Rng>(best: &[f64], rng: &mut R) -> usize {
    let n = best.len();
    let total: f64 = best.iter().sum();
    if total <= 0.0 {
        return rng.random_range(0..n);
    }
    let mut t = rng.random::<f64>() * total;
    for (i, &b) in best.iter().enumerate() {
        if t < b {
            return i;
        }
        t -= b;
    }
    n - 1
}

/// Squared distances of `a` to four rows, each summed in coordinate order
/// like `dist2` (the same sums, side by side: their chains overlap).
#[inline]
fn dist2_4(a: &[f64], b: [&[f64]; 4]) -> [f64; 4] {
    let mut s = [0.0; 4];
    for (t, &p) in a.iter().enumerate() {
        for r in 0..4 {
            let e = p - b[r][t];
            s[r] += e * e;
        }
    }
    s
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

    /// k-means as one distance at a time computes it (the order the interleaved
    /// distances keep), on the same draws.
    fn kmeans_one_at_a_time(x: &[f64], d: usize, k: usize, iters: usize, rng: &mut impl Rng) -> Vec<f64> {
        let n = x.len() / d;
        let row = |i: usize| &x[i * d..(i + 1) * d];
        let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| (p - q) * (p - q)).sum::<f64>();
        let first = rng.random_range(0..n);
        let mut c = row(first).to_vec();
        let mut best: Vec<f64> = (0..n).map(|i| dist2(row(i), row(first))).collect();
        for _ in 1..k {
            c.extend_from_slice(row(plus_plus_pick(&best, rng)));
            let s = c.len() - d;
            (0..n).for_each(|i| best[i] = best[i].min(dist2(row(i), &c[s..])));
        }
        for _ in 0..iters {
            let assign: Vec<usize> = (0..n)
                .map(|i| {
                    let ds = (0..k).map(|j| dist2(row(i), &c[j * d..(j + 1) * d]));
                    ds.enumerate().fold((0, f64::INFINITY), |b, (j, v)| if v < b.1 { (j, v) } else { b }).0
                })
                .collect();
            let mut sums = vec![0.0; k * d];
            let mut counts = vec![0usize; k];
            for i in 0..n {
                counts[assign[i]] += 1;
                (0..d).for_each(|t| sums[assign[i] * d + t] += x[i * d + t]);
            }
            for j in (0..k).filter(|&j| counts[j] > 0) {
                (0..d).for_each(|t| c[j * d + t] = sums[j * d + t] / counts[j] as f64);
            }
        }
        c
    }

    #[test]
    fn the_interleaved_distances_give_the_one_at_a_time_centres_bit_for_bit() {
        for (n, d, k) in [(203, 28, 17), (150, 21, 8), (37, 3, 5)] {
            let mut g = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
            let x: Vec<f64> = (0..n * d).map(|i| (i as f64 * 0.618).sin() * 3.0 + g.random::<f64>()).collect();
            // 3 Lloyd iterations: no early stop in either (the reference has none)
            let fast = kmeans(&x, d, k, 3, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9)).unwrap();
            let slow = kmeans_one_at_a_time(&x, d, k, 3, &mut rand_chacha::ChaCha8Rng::seed_from_u64(9));
            assert!(fast.iter().zip(&slow).all(|(a, b)| a.to_bits() == b.to_bits()), "n {n} d {d} k {k}");
        }
    }
}
