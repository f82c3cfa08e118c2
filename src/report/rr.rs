//! The Rerun SDK as harness uses it. harness depends on Rerun's SDK crates
//! themselves — `re_sdk` (the recording stream and its file sink),
//! `re_sdk_types` (the archetypes, components and blueprint types) and
//! `re_log_encoding` (reading an `.rrd` back) — rather than on the `rerun`
//! crate, a facade over the same `re_sdk` whose own dependencies also compile
//! Rerun's catalog client, its sign-in (TLS with aws-lc), a chunk store and
//! an entity database that writing a file never uses (Cargo.toml says how
//! much build time that saves). The names below are the facade's; what they
//! do not cover is used from `re_sdk_types` and `re_log_encoding` directly.

pub use re_sdk::{blueprint, log, RecordingStream, RecordingStreamBuilder};
pub use re_sdk_types::archetypes::{
    Boxes3D, Capsules3D, Ellipsoids3D, LineStrips2D, LineStrips3D, Points2D, Points3D, Scalars, SeriesLines,
    TextDocument, TextLog, Transform3D, ViewCoordinates,
};
pub use re_sdk_types::components::Color;
pub use re_sdk_types::datatypes::Quaternion;
pub use re_sdk_types::{AsComponents, ComponentDescriptor, ComponentIdentifier};

#[cfg(test)]
mod tests {
    #[test]
    fn the_recorded_version_is_the_sdk_that_writes_the_file() {
        let built = re_sdk::build_info().version.to_string();
        assert_eq!(
            crate::report::entities::RERUN_VERSION,
            built,
            "report.json's versions.rerun must name the SDK built in"
        );
    }
}
