//! Loop records ([`harness::eval::loop_cache`]): a rollout's figures come
//! back from its record bit for bit, under an address that each input of the
//! rollout changes, and a damaged record is caught and replaced.

use harness::control::reference::{build, ReferenceSection};
use harness::control::{run_closed_loop, Feedforward, LoopSettings};
use harness::data::motion::Sampled;
use harness::eval::loop_cache::{identity, Divergence, Recorded, Records, Reduced, Source, What};
use harness::eval::results::Nmse;
use harness::learn::cache::FitCache;
use harness::sim::plant::Plant;

use crate::common::*;

fn reference(p: &mut Plant) -> Sampled {
    let rf = ReferenceSection {
        kind: "figure8".into(),
        name: Some("f".into()),
        period_s: 2.0,
        cycles: 1.0,
        ..Default::default()
    };
    build(&rf, 1000.0, p).unwrap()
}

fn settings() -> LoopSettings {
    LoopSettings::exact([60.0, 60.0, 30.0, 30.0, 6.0, 6.0, 6.0], [6.0, 6.0, 3.0, 3.0, 0.3, 0.3, 0.3], 1)
}

/// A cache in a fresh directory, the shipped plant, a figure-eight on it and exact feedback.
fn setup() -> (tempfile::TempDir, FitCache, Plant, Sampled, LoopSettings) {
    let d = tempdir();
    let cache = FitCache::new(d.path().join("cache"));
    let mut p = plant();
    let r = reference(&mut p);
    (d, cache, p, r, settings())
}

fn one_ulp_up(x: &mut f64) {
    *x = f64::from_bits(x.to_bits() + 1);
}

#[test]
fn each_input_of_a_rollout_changes_its_records_address() {
    let (_d, cache, p, r, ls) = setup();
    let at = |p: &Plant, ls: &LoopSettings, r: &Sampled, what: What, id: &[u8; 32]| {
        Records::new(Some(&cache), p, ls).expect("a cache and a readable executable").address(what, r, id)
    };
    let rb = identity("rigid_body", &Feedforward::RigidBody, &[]).unwrap();
    let addr = at(&p, &ls, &r, What::Rollout, &rb);
    assert_eq!(addr.len(), 64);
    assert_eq!(at(&plant(), &settings(), &reference(&mut plant()), What::Rollout, &rb), addr, "equal inputs");
    let mut others = Vec::new();
    let mut g = settings();
    one_ulp_up(&mut g.kp[3]);
    others.push(("a gain one ulp up", at(&p, &g, &r, What::Rollout, &rb)));
    let mut g = settings();
    g.noise_seed = 1;
    others.push(("the noise seed", at(&p, &g, &r, What::Rollout, &rb)));
    let mut g = settings();
    g.preview = 3;
    others.push(("the preview", at(&p, &g, &r, What::Rollout, &rb)));
    let mut cfg = p.config().clone();
    one_ulp_up(&mut cfg.nonlinearity.friction.as_mut().expect("friction on").coulomb[2]);
    others.push(("a friction level one ulp up", at(&Plant::new(&arm(), cfg).unwrap(), &ls, &r, What::Rollout, &rb)));
    let mut cfg = p.config().clone();
    let e = cfg.nominal_error.as_mut().expect("figure8.toml draws a nominal error");
    one_ulp_up(&mut e.mass[4]);
    others.push(("the nominal model's error", at(&Plant::new(&arm(), cfg).unwrap(), &ls, &r, What::Rollout, &rb)));
    let mut r2 = r.clone();
    one_ulp_up(&mut r2.qd[r.len() / 2][4]);
    others.push(("one reference sample one ulp up", at(&p, &ls, &r2, What::Rollout, &rb)));
    let gravity = identity("gravity", &Feedforward::Gravity, &[]).unwrap();
    others.push(("another feedforward", at(&p, &ls, &r, What::Rollout, &gravity)));
    let renamed = identity("rigid_body_2", &Feedforward::RigidBody, &[]).unwrap();
    others.push(("another controller name", at(&p, &ls, &r, What::Rollout, &renamed)));
    others.push(("an nMSE instead of a rollout", at(&p, &ls, &r, What::FeedforwardNmse, &rb)));
    for (i, (what, a)) in others.iter().enumerate() {
        assert_ne!(a, &addr, "{what}");
        for (other, b) in &others[..i] {
            assert_ne!(a, b, "{what} and {other}");
        }
    }
}

#[test]
fn a_rollouts_figures_come_back_from_its_record_bit_for_bit_and_a_damaged_record_is_replaced() {
    let (d, cache, mut p, r, ls) = setup();
    let rec = Records::new(Some(&cache), &p, &ls).unwrap();
    let addr = rec.address(What::Rollout, &r, &identity("rigid_body", &Feedforward::RigidBody, &[]).unwrap());
    let run =
        |p: &mut Plant| Reduced::of(&run_closed_loop(p, &r, &ls, &Feedforward::RigidBody, "rigid_body"), &r, None);
    let (live, s) = rec.recorded(&addr, || run(&mut p));
    assert_eq!(s, Source::Run { stored: Ok(()) });
    let t = live.outcome.as_ref().expect("rigid_body tracks the figure-eight");
    assert!(t.rmse_rad > 0.0 && t.ticks == r.len(), "{t:?}");
    let (read, s) = rec.recorded(&addr, || -> Reduced { panic!("read from its record, not simulated") });
    assert_eq!(s, Source::Cached);
    assert_eq!(read.figures(), live.figures(), "bit for bit");
    // a digit of its numbers changed: caught by the checksum, simulated anew and replaced
    let path = d.path().join("cache/loops").join(&addr[..2]).join(format!("{addr}.json"));
    let text = std::fs::read_to_string(&path).unwrap();
    let at = text.find("\"numbers\":[").expect("a record holds its numbers") + 11;
    let digit = if &text[at..at + 1] == "1" { "2" } else { "1" };
    std::fs::write(&path, format!("{}{digit}{}", &text[..at], &text[at + 1..])).unwrap();
    let (again, s) = rec.recorded(&addr, || run(&mut p));
    assert!(matches!(&s, Source::Rerun { why, stored: Ok(()) } if why.contains("checksum mismatch")), "{s:?}");
    assert_eq!(again.figures(), live.figures());
    assert_eq!(rec.recorded(&addr, || -> Reduced { panic!("replaced") }).1, Source::Cached);
    // not JSON: said and replaced
    std::fs::write(&path, "{ not a record").unwrap();
    let (_, s) = rec.recorded(&addr, || run(&mut p));
    assert!(matches!(&s, Source::Rerun { why, .. } if why.contains("does not read")), "{s:?}");
    // a divergence, ILC's curve and an nMSE round-trip bit for bit, a figure of another shape does not read
    let div = Reduced {
        outcome: Err(Divergence { at_s: 0.1 + 0.2, message: "MuJoCo: unstable".into(), ticks: 301 }),
        curve: Some((vec![0.1, f64::MIN_POSITIVE, 1.0 / 3.0], Some(2))),
    };
    let back = Reduced::of_figures(&div.figures()).unwrap();
    assert_eq!(back.figures(), div.figures());
    assert_eq!(back.outcome.unwrap_err(), div.outcome.clone().unwrap_err());
    let n = Nmse { nmse_mean: 1.0 / 7.0, nmse_per_joint: std::array::from_fn(|j| (j as f64 + 0.1).sqrt()) };
    assert_eq!(Nmse::of_figures(&n.figures()), Some(n.clone()));
    assert!(Nmse::of_figures(&live.figures()).is_none() && Reduced::of_figures(&n.figures()).is_none());
}
