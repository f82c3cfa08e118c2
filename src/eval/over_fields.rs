//! Aggregation over seeds of a typed struct, field by field ([`Over`]), for
//! the sections whose shape is their own (the identified baselines'
//! parameters, grids and delay curve; the training data's sizes): a number
//! is an [`Agg`] (written `<key>`, `<key>_std`, `<key>_worst`: the largest),
//! as an array element its mean alone; an array the element-wise aggregate
//! of arrays of one length; a label (a string, a boolean, a form) a
//! [`Label`], kept where every seed has the same; a struct declared with
//! [`over_struct!`] its fields' aggregates, under their names. Where the
//! seeds differ — arrays of different lengths, a value on some seeds and
//! null on others, a label that is not the same on every seed — nothing is
//! substituted: the value is a [`Differ`] naming the field and the seeds,
//! which a gate reads as no number and names.

use serde::ser::{SerializeMap, SerializeSeq, Serializer};
use serde::Serialize;
use serde_json::Value;

use crate::eval::over_seeds::{json_of, seeds_at, Agg, Cell, Differ, ToCell, Worse};

/// Where a value lies in the report, and the seeds its values come from (in order).
#[derive(Clone, Debug)]
pub struct Path<'a> {
    pub field: String,
    pub seeds: &'a [u64],
}

impl<'a> Path<'a> {
    pub fn new(field: &str, seeds: &'a [u64]) -> Path<'a> {
        Path { field: field.to_string(), seeds }
    }
    pub fn child(&self, name: &str) -> Path<'a> {
        Path { field: format!("{}.{name}", self.field), seeds: self.seeds }
    }
    fn differ<T: Serialize>(&self, why: String, xs: &[&T]) -> Differ {
        Differ { why, field: self.field.clone(), per_seed: xs.iter().map(json_of).collect() }
    }
}

/// A per-seed value that aggregates over seeds into [`Over::Out`].
pub trait Over: Serialize + Sized {
    type Out: Field + Serialize;
    /// Whether it aggregates as one number (the reason where some seed has
    /// none then says "not a number", as for any number some seed lacks).
    const NUMBER: bool = false;
    /// `xs`: one value per seed of `at.seeds`, in order.
    fn over(xs: &[&Self], at: &Path) -> Self::Out;
}

/// An aggregate written as a field of its parent (an [`Agg`] adds `_std` and `_worst`).
pub trait Field {
    fn write<M: SerializeMap>(&self, key: &str, m: &mut M) -> Result<(), M::Error>
    where
        Self: Serialize,
    {
        m.serialize_entry(key, self)
    }
}

/// A struct's aggregate: its fields, written into the parent's map (so that
/// one can be flattened into another, as serde's `flatten` does per seed).
pub trait Fields {
    fn write_fields<M: SerializeMap>(&self, m: &mut M) -> Result<(), M::Error>;
}

impl Field for Agg {
    fn write<M: SerializeMap>(&self, key: &str, m: &mut M) -> Result<(), M::Error> {
        Agg::write(self, key, m)
    }
}

fn numbers<T: ToCell>(xs: &[&T], at: &Path) -> Agg {
    let cells: Vec<Cell> = xs.iter().map(|x| x.cell()).collect();
    Agg::of(&cells, Worse::Larger, &at.field, at.seeds)
}

impl Over for f64 {
    type Out = Agg;
    const NUMBER: bool = true;
    fn over(xs: &[&f64], at: &Path) -> Agg {
        numbers(xs, at)
    }
}

impl Over for usize {
    type Out = Agg;
    const NUMBER: bool = true;
    fn over(xs: &[&usize], at: &Path) -> Agg {
        numbers(xs, at)
    }
}

/// A label over seeds: the same on every seed, or where it differs.
#[derive(Clone, Debug)]
pub enum Label {
    Same(Value),
    Differ(Differ),
}

impl Label {
    pub fn of<T: Serialize>(xs: &[&T], at: &Path) -> Label {
        let v: Vec<Value> = xs.iter().map(json_of).collect();
        let Some(first) = v.first() else { return Label::Same(Value::Null) };
        if v.iter().all(|x| x == first) {
            return Label::Same(first.clone());
        }
        let why = format!("differs from the first seed's on {}", seeds_at(at.seeds, |i| v[i] != *first));
        Label::Differ(at.differ(why, xs))
    }
}

impl Serialize for Label {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Label::Same(v) => v.serialize(s),
            Label::Differ(d) => d.serialize(s),
        }
    }
}

impl Field for Label {}

/// Types that aggregate as a [`Label`].
macro_rules! labels {
    ($($t:ty),* $(,)?) => {
        $(impl Over for $t {
            type Out = Label;
            fn over(xs: &[&$t], at: &Path) -> Label {
                Label::of(xs, at)
            }
        })*
    };
}

labels!(
    bool,
    String,
    &'static str,
    crate::control::friction::FrictionForm,
    crate::control::identified::IdentifiedSource
);

/// An optional value over seeds: null on every seed, there on every seed
/// (its aggregate), or where it is on some seeds only.
#[derive(Clone, Debug)]
pub enum OptionOver<A> {
    Null,
    Some(A),
    Differ(Differ),
}

impl<A: Serialize> Serialize for OptionOver<A> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            OptionOver::Null => s.serialize_none(),
            OptionOver::Some(a) => a.serialize(s),
            OptionOver::Differ(d) => d.serialize(s),
        }
    }
}

impl<A: Field + Serialize> Field for OptionOver<A> {
    fn write<M: SerializeMap>(&self, key: &str, m: &mut M) -> Result<(), M::Error> {
        match self {
            OptionOver::Some(a) => a.write(key, m),
            _ => m.serialize_entry(key, self),
        }
    }
}

impl<T: Over> Over for Option<T> {
    type Out = OptionOver<T::Out>;
    fn over(xs: &[&Option<T>], at: &Path) -> OptionOver<T::Out> {
        let some: Vec<&T> = xs.iter().filter_map(|x| x.as_ref()).collect();
        if some.is_empty() {
            return OptionOver::Null;
        }
        if some.len() == xs.len() {
            return OptionOver::Some(T::over(&some, at));
        }
        // a number (or an object) on some seeds: named where it is not; a
        // null first seed: named where the others are not null
        let what = if T::NUMBER { "a number" } else { "an object" };
        let why = if T::NUMBER || xs[0].is_some() {
            format!("not {what} on {}", seeds_at(at.seeds, |i| xs[i].is_none()))
        } else {
            format!("differs from the first seed's on {}", seeds_at(at.seeds, |i| xs[i].is_some()))
        };
        OptionOver::Differ(at.differ(why, xs))
    }
}

/// An array over seeds: element by element where every seed's has the same
/// length (`field[i]` each), else where the lengths differ.
#[derive(Clone, Debug)]
pub enum ArrayOver<A> {
    Elements(Vec<A>),
    Differ(Differ),
}

impl<A: Serialize> Serialize for ArrayOver<A> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            ArrayOver::Elements(v) => v.serialize(s),
            ArrayOver::Differ(d) => d.serialize(s),
        }
    }
}

impl<A> Field for ArrayOver<A> {}

fn elements<T: Over, X: Serialize>(rows: &[&[T]], xs: &[&X], at: &Path) -> ArrayOver<T::Out> {
    let n = rows.first().map_or(0, |r| r.len());
    if rows.iter().any(|r| r.len() != n) {
        let lens: Vec<String> = rows.iter().map(|r| r.len().to_string()).collect();
        return ArrayOver::Differ(at.differ(format!("arrays of lengths {} over the seeds", lens.join(", ")), xs));
    }
    ArrayOver::Elements(
        (0..n)
            .map(|i| {
                let col: Vec<&T> = rows.iter().map(|r| &r[i]).collect();
                T::over(&col, &Path { field: format!("{}[{i}]", at.field), seeds: at.seeds })
            })
            .collect(),
    )
}

impl<T: Over> Over for Vec<T> {
    type Out = ArrayOver<T::Out>;
    fn over(xs: &[&Vec<T>], at: &Path) -> ArrayOver<T::Out> {
        elements(&xs.iter().map(|x| x.as_slice()).collect::<Vec<_>>(), xs, at)
    }
}

impl<T: Over, const N: usize> Over for [T; N]
where
    [T; N]: Serialize,
{
    type Out = ArrayOver<T::Out>;
    fn over(xs: &[&[T; N]], at: &Path) -> ArrayOver<T::Out> {
        elements(&xs.iter().map(|x| x.as_slice()).collect::<Vec<_>>(), xs, at)
    }
}

/// A pair (a curve's point, written [a, b]) element by element.
#[derive(Clone, Debug)]
pub struct PairOver<A, B>(pub A, pub B);

impl<A: Serialize, B: Serialize> Serialize for PairOver<A, B> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut q = s.serialize_seq(Some(2))?;
        q.serialize_element(&self.0)?;
        q.serialize_element(&self.1)?;
        q.end()
    }
}

impl<A, B> Field for PairOver<A, B> {}

impl<A: Over, B: Over> Over for (A, B) {
    type Out = PairOver<A::Out, B::Out>;
    fn over(xs: &[&(A, B)], at: &Path) -> Self::Out {
        let first: Vec<&A> = xs.iter().map(|x| &x.0).collect();
        let second: Vec<&B> = xs.iter().map(|x| &x.1).collect();
        let at_i = |i: usize| Path { field: format!("{}[{i}]", at.field), seeds: at.seeds };
        PairOver(A::over(&first, &at_i(0)), B::over(&second, &at_i(1)))
    }
}

/// Declares the aggregate `$out` of the struct `$src` (listing its
/// serialised fields with their types): `#[flatten]` for a field serde
/// flattens (its aggregate's fields are written into this one's map, under
/// this one's path), `#[label]` for one aggregated as a [`Label`] whatever
/// its type (a list of indices, say, that means nothing as a mean).
#[macro_export]
macro_rules! over_struct {
    ($(#[$doc:meta])* $src:ty => $out:ident { $($(#[$how:ident])? $f:ident : $t:ty),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Debug)]
        pub struct $out { $(pub $f: $crate::over_struct!(@out $($how)? $t),)* }

        impl $crate::eval::over_fields::Over for $src {
            type Out = $out;
            fn over(xs: &[&Self], at: &$crate::eval::over_fields::Path) -> $out {
                $out { $($f: $crate::over_struct!(@over $($how)? xs, $f, at),)* }
            }
        }

        impl $crate::eval::over_fields::Fields for $out {
            fn write_fields<M: serde::ser::SerializeMap>(&self, m: &mut M) -> Result<(), M::Error> {
                $($crate::over_struct!(@write $($how)? self, $f, m);)*
                Ok(())
            }
        }

        impl serde::Serialize for $out {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                use serde::ser::SerializeMap as _;
                let mut m = s.serialize_map(None)?;
                $crate::eval::over_fields::Fields::write_fields(self, &mut m)?;
                m.end()
            }
        }

        impl $crate::eval::over_fields::Field for $out {}
    };
    (@out flatten $t:ty) => { <$t as $crate::eval::over_fields::Over>::Out };
    (@out label $t:ty) => { $crate::eval::over_fields::Label };
    (@out $t:ty) => { <$t as $crate::eval::over_fields::Over>::Out };
    (@over flatten $xs:ident, $f:ident, $at:ident) => {
        $crate::eval::over_fields::Over::over(&$xs.iter().map(|x| &x.$f).collect::<Vec<_>>(), $at)
    };
    (@over label $xs:ident, $f:ident, $at:ident) => {
        $crate::eval::over_fields::Label::of(&$xs.iter().map(|x| &x.$f).collect::<Vec<_>>(), &$at.child(stringify!($f)))
    };
    (@over $xs:ident, $f:ident, $at:ident) => {
        $crate::eval::over_fields::Over::over(&$xs.iter().map(|x| &x.$f).collect::<Vec<_>>(), &$at.child(stringify!($f)))
    };
    (@write flatten $s:ident, $f:ident, $m:ident) => {
        $crate::eval::over_fields::Fields::write_fields(&$s.$f, $m)?
    };
    (@write label $s:ident, $f:ident, $m:ident) => {
        $crate::eval::over_fields::Field::write(&$s.$f, stringify!($f), $m)?
    };
    (@write $s:ident, $f:ident, $m:ident) => {
        $crate::eval::over_fields::Field::write(&$s.$f, stringify!($f), $m)?
    };
}
