//! The registry: every model kind harness fits, one line each in [`KINDS`],
//! and what [`ModelKind`] and [`ModelParams`] learn from it (names, labels,
//! consts, defaults, checks). A new kind is its own file (implementing
//! [`crate::learn::kind::Kind`]) and one line here.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::id::{ModelKind, ModelParams};
use super::kind::Kind;
use super::params::ModelsSection;
use super::FitError;

/// Every model kind harness fits, in the order of the paper's table. A new
/// kind is its own file and one line here.
pub static KINDS: [&dyn Kind; 9] = [
    &super::linear::LinearKind,
    &super::rbf::RbfKind,
    &super::svr::SvrKind,
    &super::gp::GpKind,
    &super::tensor::kind::TUCKER,
    &super::tensor::kind::PARAFAC,
    &super::tensor::kind::TUCKER_SHARED,
    &super::tensor::kind::TUCKER_AFFINE,
    &super::window::WindowRidgeKind,
];

#[allow(non_upper_case_globals)]
impl ModelKind {
    pub const Linear: ModelKind = ModelKind(0);
    pub const Rbf: ModelKind = ModelKind(1);
    pub const Svr: ModelKind = ModelKind(2);
    pub const Gp: ModelKind = ModelKind(3);
    pub const Tucker: ModelKind = ModelKind(4);
    pub const Parafac: ModelKind = ModelKind(5);
    pub const TuckerShared: ModelKind = ModelKind(6);
    pub const TuckerAffine: ModelKind = ModelKind(7);
    pub const WindowRidge: ModelKind = ModelKind(8);

    /// Every kind, in table order.
    pub fn all() -> impl Iterator<Item = ModelKind> {
        (0..KINDS.len()).map(|i| ModelKind(i as u8))
    }

    /// What the kind does.
    pub fn spec(self) -> &'static dyn Kind {
        KINDS[self.0 as usize]
    }

    pub fn name(self) -> &'static str {
        self.spec().name()
    }

    pub fn label(self) -> &'static str {
        self.spec().label()
    }

    /// The label of this kind with the settings `p`, where they change what
    /// it is: a GP on inducing inputs is a sparse GP.
    pub fn label_for(self, p: &super::ModelParams) -> String {
        match (self, p.get::<super::params::GpParams>()) {
            (ModelKind::Gp, Some(g)) if g.inducing > 0 => {
                format!("GP (sparse, {} inducing inputs, ARD squared exp.)", g.inducing)
            }
            _ => self.label().to_string(),
        }
    }

    pub fn parse(s: &str) -> Option<ModelKind> {
        ModelKind::all().find(|k| k.name() == s)
    }
}

impl fmt::Display for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl fmt::Debug for ModelKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl Serialize for ModelKind {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for ModelKind {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        ModelKind::parse(&s).ok_or_else(|| {
            let names: Vec<&str> = ModelKind::all().map(|k| k.name()).collect();
            serde::de::Error::custom(format!("unknown model kind `{s}`, expected one of {}", names.join(", ")))
        })
    }
}

impl ModelParams {
    /// The defaults of a kind.
    pub fn default_for(kind: ModelKind) -> ModelParams {
        kind.spec().params_in(kind, &ModelsSection::default())
    }
    pub fn check(&self) -> Result<(), FitError> {
        self.kind().spec().check(self)
    }
    /// Worker threads (0 in the parameters = all cores).
    pub fn threads(&self) -> usize {
        match self.kind().spec().threads(self) {
            0 => super::default_threads(),
            t => t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_registry_and_the_named_kinds_agree() {
        let names: Vec<&str> = ModelKind::all().map(|k| k.name()).collect();
        assert_eq!(
            names,
            ["linear", "rbf", "svr", "gp", "tucker", "parafac", "tucker_shared", "tucker_affine", "window_ridge"]
        );
        assert_eq!(ModelKind::TuckerAffine.name(), "tucker_affine");
        assert_eq!(ModelKind::Gp.name(), "gp");
        for k in ModelKind::all() {
            assert_eq!(ModelKind::parse(k.name()), Some(k));
            assert_eq!(ModelParams::default_for(k).kind(), k);
            ModelParams::default_for(k).check().unwrap();
        }
    }
}
