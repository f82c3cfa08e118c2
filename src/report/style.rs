//! Colours and the font of recordings and plots, from `assets/` (compiled in,
//! so the binary needs no files at run time).
//!
//! `assets/colors.toml` gives each controller one colour, used for its arm,
//! trail and series in the Rerun recording and for its lines and bars in the
//! PNG plots, so a controller looks the same everywhere.

use std::collections::BTreeMap;
use std::sync::OnceLock;

/// The colour table as shipped.
pub const COLORS_TOML: &str = include_str!("../../assets/colors.toml");
/// The font of the PNG plots (DejaVu Sans, Bitstream Vera licence: `assets/fonts/LICENSE-DejaVu.txt`).
pub const FONT_TTF: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

pub type Rgb = [u8; 3];

#[derive(Debug)]
pub struct Palette {
    pub reference: Rgb,
    pub controllers: BTreeMap<String, Rgb>,
    pub joints: Vec<Rgb>,
    pub fallback: Vec<Rgb>,
}

fn hex(key: &str, s: &str) -> Result<Rgb, String> {
    let h = s
        .strip_prefix('#')
        .filter(|h| h.len() == 6)
        .ok_or_else(|| format!("{key}: expected \"#rrggbb\", got {s:?}"))?;
    let byte = |i: usize| u8::from_str_radix(&h[i..i + 2], 16).map_err(|_| format!("{key}: not hex: {s:?}"));
    Ok([byte(0)?, byte(2)?, byte(4)?])
}

impl Palette {
    /// Parses a colour table in the format of `assets/colors.toml`.
    pub fn parse(text: &str) -> Result<Palette, String> {
        let v: toml::Table = text.parse().map_err(|e: toml::de::Error| e.message().to_string())?;
        let table = |k: &str| v.get(k).and_then(|t| t.as_table()).ok_or_else(|| format!("missing table [{k}]"));
        let list = |k: &str| -> Result<Vec<Rgb>, String> {
            let a = table(k)?
                .get("colors")
                .and_then(|c| c.as_array())
                .ok_or_else(|| format!("{k}.colors: expected a list"))?;
            a.iter().enumerate().map(|(i, c)| hex(&format!("{k}.colors[{i}]"), c.as_str().unwrap_or(""))).collect()
        };
        let reference = hex("reference.path", table("reference")?.get("path").and_then(|p| p.as_str()).unwrap_or(""))?;
        let mut controllers = BTreeMap::new();
        for (k, c) in table("controllers")? {
            controllers.insert(k.clone(), hex(&format!("controllers.{k}"), c.as_str().unwrap_or(""))?);
        }
        let joints = list("joints")?;
        let fallback = list("fallback")?;
        if joints.len() < crate::sim::arm::NJ || fallback.is_empty() {
            return Err(format!("joints.colors needs {} entries and fallback.colors one", crate::sim::arm::NJ));
        }
        Ok(Palette { reference, controllers, joints, fallback })
    }

    /// The colour of a controller (see the module docs for the rule).
    pub fn controller(&self, name: &str) -> Rgb {
        if let Some(c) = self.controllers.get(name) {
            return *c;
        }
        if let Some(c) = name.strip_suffix("_residual").and_then(|k| self.controllers.get(k)) {
            return c.map(|x| (x as f64 * 0.6).round() as u8);
        }
        let h = name.bytes().fold(0u64, |h, b| h.wrapping_mul(31).wrapping_add(b as u64));
        self.fallback[(h % self.fallback.len() as u64) as usize]
    }

    pub fn joint(&self, j: usize) -> Rgb {
        self.joints[j % self.joints.len()]
    }
}

/// The shipped palette.
pub fn palette() -> &'static Palette {
    static P: OnceLock<Palette> = OnceLock::new();
    P.get_or_init(|| Palette::parse(COLORS_TOML).expect("assets/colors.toml is valid (checked by a test)"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_controller_has_its_own_colour() {
        let p = Palette::parse(COLORS_TOML).unwrap();
        let mut names: Vec<String> = crate::control::BASELINES.iter().map(|s| s.to_string()).collect();
        for k in crate::learn::ModelKind::all() {
            names.push(k.name().to_string());
            names.push(format!("{}_residual", k.name()));
        }
        let colours: Vec<Rgb> = names.iter().map(|n| p.controller(n)).collect();
        for i in 0..names.len() {
            for j in 0..i {
                assert_ne!(colours[i], colours[j], "{} and {} share a colour", names[i], names[j]);
            }
            assert_ne!(colours[i], p.reference, "{} looks like the reference", names[i]);
        }
        // residual twins: the plain kind's colour, darker
        let (t, tr) = (p.controller("tucker"), p.controller("tucker_residual"));
        assert_eq!(tr, t.map(|x| (x as f64 * 0.6).round() as u8));
        // a name the table does not know: one of the fallback colours, picked from the
        // name alone, so a fresh palette (another run, another process) gives it the same
        let fresh = Palette::parse(COLORS_TOML).unwrap();
        for n in ["my_model", "mlp", "lagrangian_net"] {
            assert!(p.fallback.contains(&p.controller(n)), "{n}: {:?} is not a fallback colour", p.controller(n));
            assert_eq!(p.controller(n), fresh.controller(n), "{n}");
        }
        // and not all unknown names alike
        assert_ne!(p.controller("my_model"), p.controller("lagrangian_net"));
    }

    #[test]
    fn a_bad_colour_table_is_named() {
        let e = Palette::parse(&COLORS_TOML.replace("\"#2ca02c\"", "\"green\"")).unwrap_err();
        assert!(e.contains("\"green\""), "{e}");
        assert!(Palette::parse("[reference]\npath = \"#000000\"").unwrap_err().contains("[controllers]"));
    }
}
