//! What names a kind and its hyperparameters without knowing the kinds:
//! [`ModelKind`] (an index into the registry, [`crate::learn::registry`],
//! which gives its names and consts) and [`ModelParams`] (a kind with its
//! hyperparameters behind [`Hyper`]). The trait the kinds implement
//! ([`crate::learn::kind`]) and the registry both build on this file.

use std::any::Any;
use std::fmt;

use serde::Serialize;

/// A model kind: an index into [`crate::learn::registry::KINDS`], which names
/// the kinds and gives their consts (`ModelKind::Tucker`, …).
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ModelKind(pub(crate) u8);

/// A kind's hyperparameters, whatever their type.
pub trait Hyper: Any + Send + Sync + fmt::Debug {
    /// As a model file and the fit cache store them (the struct's own field order).
    fn json(&self) -> String;
    fn clone_box(&self) -> Box<dyn Hyper>;
    fn as_any(&self) -> &dyn Any;
    fn as_any_mut(&mut self) -> &mut dyn Any;
}

impl<T: Serialize + Clone + fmt::Debug + Send + Sync + 'static> Hyper for T {
    fn json(&self) -> String {
        serde_json::to_string(self).expect("parameters serialise")
    }
    fn clone_box(&self) -> Box<dyn Hyper> {
        Box::new(self.clone())
    }
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn as_any_mut(&mut self) -> &mut dyn Any {
        self
    }
}

/// The hyperparameters of one kind.
#[derive(Debug)]
pub struct ModelParams {
    kind: ModelKind,
    hyper: Box<dyn Hyper>,
}

impl Clone for ModelParams {
    fn clone(&self) -> Self {
        ModelParams { kind: self.kind, hyper: self.hyper.clone_box() }
    }
}

impl PartialEq for ModelParams {
    fn eq(&self, o: &Self) -> bool {
        self.kind == o.kind && self.hyper.json() == o.hyper.json()
    }
}

impl ModelParams {
    /// `p` as the parameters of `kind` (the type the kind expects; checked by [`ModelParams::get`]).
    pub fn new<T: Hyper>(kind: ModelKind, p: T) -> ModelParams {
        ModelParams { kind, hyper: Box::new(p) }
    }
    pub fn kind(&self) -> ModelKind {
        self.kind
    }
    /// The parameters as their type (None for another kind's type).
    pub fn get<T: 'static>(&self) -> Option<&T> {
        self.hyper.as_any().downcast_ref()
    }
    pub fn get_mut<T: 'static>(&mut self) -> Option<&mut T> {
        self.hyper.as_any_mut().downcast_mut()
    }
    /// As stored in model files and hashed by the fit cache.
    pub fn json(&self) -> String {
        self.hyper.json()
    }
}
