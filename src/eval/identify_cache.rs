//! Identification records: the solutions of each identification grid
//! (`control::identify::select`, one least-squares solve per candidate,
//! most of them a Levenberg–Marquardt projection onto physical parameters),
//! stored in the fit cache's directory under `identification/` so that a
//! run whose training rows, description and settings are an earlier one's
//! reads them instead of solving again.
//!
//! A record's address is the SHA-256 of the code's identity (the executable's
//! own SHA-256 with the compiler, C library, CPU path and MuJoCo version, as
//! for the loop records) and of the grid's key (`control::identify::grid_key`:
//! the training Gram's normal equations and the prior bit for bit, the
//! layout, the candidates, what is freed, whether θ is kept physical). Each
//! solution's parameters are kept as their bits with a SHA-256 over them; a
//! record that cannot be used is said, solved anew and replaced. Only the
//! solves are stored: the validation scores, the choice and everything the
//! report says of it are computed from them as without a record.

use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use nalgebra::DVector;

use crate::control::identify::{GridStore, IdentifyError, Solved};
use crate::control::physical::Projection;
use crate::eval::loop_cache::{Figures, Recorded, Records};
use crate::learn::cache::FitCache;

/// The directory of the identification records under the cache.
pub const KIND: &str = "identification";

/// A grid's solutions, in grid order.
struct Grid(Vec<Solved>);

fn put(out: &mut Vec<u64>, v: &DVector<f64>) {
    out.push(v.len() as u64);
    out.extend(v.iter().map(|x| x.to_bits()));
}

impl Recorded for Grid {
    fn figures(&self) -> Figures {
        let mut n = vec![self.0.len() as u64];
        for s in &self.0 {
            put(&mut n, &s.theta);
            put(&mut n, &s.unconstrained);
            match &s.projection {
                None => n.push(0),
                Some(p) => {
                    n.push(1);
                    n.push(p.links_not_physical.len() as u64);
                    n.extend(p.links_not_physical.iter().map(|&l| l as u64));
                    n.extend([p.negative_coefficients as u64, p.iterations as u64]);
                }
            }
        }
        Figures::of_numbers(n)
    }

    fn of_figures(f: &Figures) -> Option<Grid> {
        let mut it = f.numbers_only()?.iter().copied();
        let count = |it: &mut dyn Iterator<Item = u64>| usize::try_from(it.next()?).ok();
        let vector = |it: &mut dyn Iterator<Item = u64>, n: usize| {
            let v: Vec<f64> = it.take(n).map(f64::from_bits).collect();
            (v.len() == n).then(|| DVector::from_vec(v))
        };
        let grid = count(&mut it)?;
        let mut out = Vec::with_capacity(grid.min(1 << 16));
        for _ in 0..grid {
            let n = count(&mut it)?;
            let theta = vector(&mut it, n)?;
            let n = count(&mut it)?;
            let unconstrained = vector(&mut it, n)?;
            let projection = match it.next()? {
                0 => None,
                1 => {
                    let links = count(&mut it)?;
                    let links_not_physical = (0..links).map(|_| count(&mut it)).collect::<Option<Vec<_>>>()?;
                    let (negative_coefficients, iterations) = (count(&mut it)?, count(&mut it)?);
                    Some(Projection { links_not_physical, negative_coefficients, iterations })
                }
                _ => return None,
            };
            out.push(Solved { theta, unconstrained, projection });
        }
        it.next().is_none().then_some(Grid(out))
    }
}

/// A seed's identification grids through their records (solved anew
/// without a cache); counts the grids and how many came from records.
pub struct IdentificationRecords<'a> {
    records: Option<Records<'a>>,
    pub grids: AtomicUsize,
    pub read: AtomicUsize,
    /// Why a record could not be used or stored, as they happened.
    pub problems: std::sync::Mutex<Vec<String>>,
}

impl<'a> IdentificationRecords<'a> {
    pub fn new(cache: Option<&'a FitCache>) -> IdentificationRecords<'a> {
        IdentificationRecords {
            records: Records::plain(cache, KIND, b"harness identification record\n"),
            grids: AtomicUsize::new(0),
            read: AtomicUsize::new(0),
            problems: Default::default(),
        }
    }

    fn problem(&self, what: String) {
        self.problems.lock().expect("not poisoned").push(what);
    }
}

impl GridStore for IdentificationRecords<'_> {
    fn solutions(
        &self,
        key: &[u8; 32],
        solve: &mut dyn FnMut() -> Result<Vec<Solved>, IdentifyError>,
    ) -> Result<Vec<Solved>, IdentifyError> {
        self.grids.fetch_add(1, Relaxed);
        let Some(r) = &self.records else { return solve() };
        let addr = r.address_of(key);
        match r.read::<Grid>(&addr) {
            Ok(Some(g)) => {
                self.read.fetch_add(1, Relaxed);
                return Ok(g.0);
            }
            Ok(None) => {}
            Err(why) => self.problem(format!("unusable ({why}); solved anew")),
        }
        let grid = Grid(solve()?);
        if let Err(e) = r.write(&addr, &grid) {
            self.problem(format!("not stored: {e}"));
        }
        Ok(grid.0)
    }
}
