//! The default viewer layout sent with every `harness run` recording, built
//! with the Rust SDK's `rr::blueprint` (not a file in `assets/`: the views
//! name the run's own controllers — which model tracked best is only known
//! when the run is over — and a file would have to be regenerated per run).
//!
//! Tabs, each readable on a 1,400 × 900 screen:
//!
//! | tab | views |
//! | --- | --- |
//! | Overview | 3-D view of the reference and the featured controllers' arms, trails and end-effector markers (a hidden 3-D view holds every controller); their end-effector error; the events log |
//! | Tracking error | one view per joint comparing the featured controllers; the end-effector error of every controller |
//! | Feedforward | one view per joint: the best learned model's feedforward against the oracle's |
//! | Offline | predicted against true held-out torques of the best model, per data set (static, so on every timeline); other models and the series over `sample` in hidden views |
//! | Controllers | one tab per controller: q with q_des, u_ff, u_fb, u |
//! | Report | the report and the scenario |
//!
//! The featured controllers are the best model-based baseline, the best learned
//! model (pooled RMSE over seeds) and the oracle, those of them that ran.

use crate::report::rr::blueprint::{
    Blueprint, ContainerLike, Grid, Horizontal, SelectionPanel, Spatial2DView, Spatial3DView, Tabs, TextDocumentView,
    TextLogView, TimePanel, TimeSeriesView, Vertical,
};

use re_sdk_types::blueprint::{archetypes as bp_archetypes, components as bp_components};

use crate::report::rr;

use crate::report::entities::{
    error_path, feedforward_path, scatter_path, series_path, DOC_PRACTICE, DOC_REPORT, DOC_SCENARIO, EE_MM, EVENTS,
    PRACTICE_RUN, Q_DES, REFERENCE_PATH, SAMPLE, SCATTER_LIMIT, SIM_TIME,
};

/// One offline data set in the recording.
#[derive(Debug, Clone)]
pub struct OfflineSet {
    /// `sim` or `sarcos` (the entity path part).
    pub source: String,
    /// What the rows are, for view titles ("simulated held-out episodes").
    pub label: String,
    /// The recorded models, best (lowest nMSE) first.
    pub models: Vec<String>,
}

/// The practice part of a run.
#[derive(Debug, Clone)]
pub struct PracticeLayout {
    /// The learned controllers that practised.
    pub models: Vec<String>,
    /// The practised references.
    pub references: Vec<String>,
    pub runs: usize,
    /// The model shown by default: the lowest RMSE on the practised references after the last run.
    pub best: Option<String>,
}

/// What the layout needs to know about the run.
#[derive(Debug, Clone)]
pub struct Layout {
    /// The recorded reference.
    pub reference: String,
    pub joints: Vec<String>,
    /// Every recorded controller, in report order.
    pub controllers: Vec<String>,
    /// The controllers shown by default (see the module docs).
    pub featured: Vec<String>,
    pub best_learned: Option<String>,
    pub offline: Vec<OfflineSet>,
    pub practice: Option<PracticeLayout>,
    /// Where the 3-D view's camera starts: `(eye position, look target)`, m
    /// (see [`eye_for`]); `None` leaves it to the viewer.
    pub eye: Option<([f32; 3], [f32; 3])>,
}

/// A blueprint and the view properties the SDK's builder cannot set yet:
/// `(view's blueprint path, archetype)` pairs, logged by the recorder into
/// the same blueprint store.
pub struct Built {
    pub blueprint: Blueprint,
    /// `(view's blueprint path, property name, archetype)`.
    pub properties: Vec<Property>,
}

/// A 3-D view's starting camera (z up).
type Property = (String, &'static str, Box<dyn rr::AsComponents + Send>);
fn eye_property(v: &ContainerLike, eye: Option<([f32; 3], [f32; 3])>) -> Option<Property> {
    let (pos, target) = eye?;
    let e =
        bp_archetypes::EyeControls3D::new().with_position(pos).with_look_target(target).with_eye_up([0.0, 0.0, 1.0]);
    Some((view_path(v)?, "EyeControls3D", Box::new(e)))
}

fn view_path(v: &ContainerLike) -> Option<String> {
    match v {
        ContainerLike::View(v) => Some(v.blueprint_path().to_string()),
        _ => None,
    }
}

/// A camera that sees the arm's base and the whole reference path from the
/// front, to one side and above: it looks at the middle of their bounding box
/// from 2 of its half-diagonals away (at least 1 m).
pub fn eye_for(base: [f64; 3], path: &[[f64; 3]]) -> Option<([f32; 3], [f32; 3])> {
    if path.is_empty() {
        return None;
    }
    let (mut lo, mut hi) = (base, base);
    for p in path {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    let c: Vec<f64> = (0..3).map(|i| 0.5 * (lo[i] + hi[i])).collect();
    let half = (0..3).map(|i| (hi[i] - lo[i]).powi(2)).sum::<f64>().sqrt() / 2.0;
    let n = path.len() as f64;
    let pc: Vec<f64> = (0..3).map(|i| path.iter().map(|p| p[i]).sum::<f64>() / n).collect();
    // forward: from the base to the path, horizontally; then 40° to the side and 25° up
    let (fx, fy) = (pc[0] - base[0], pc[1] - base[1]);
    let norm = (fx * fx + fy * fy).sqrt();
    let (fx, fy) = if norm > 1e-6 { (fx / norm, fy / norm) } else { (1.0, 0.0) };
    let (a, e) = (40f64.to_radians(), 25f64.to_radians());
    let (dx, dy) = (fx * a.cos() - fy * a.sin(), fx * a.sin() + fy * a.cos());
    let dist = (2.0 * half).max(1.0);
    let eye = [c[0] + dist * e.cos() * dx, c[1] + dist * e.cos() * dy, c[2] + dist * e.sin()];
    Some((eye.map(|v| v as f32), [c[0] as f32, c[1] as f32, c[2] as f32]))
}

/// View properties the builder cannot set: `(view's blueprint path, name, archetype)`.
type Properties = Vec<Property>;

/// The blueprint of a run recording: one tab each for the overview, the
/// tracking error, the feedforward, the offline scores, practice, the
/// controllers' signals and the report.
pub fn build(l: &Layout) -> Built {
    let mut properties: Properties = Vec::new();
    let mut tabs: Vec<ContainerLike> = vec![overview_tab(l, &mut properties), tracking_tab(l)];
    tabs.extend(feedforward_tab(l));
    tabs.extend(offline_tab(l, &mut properties));
    tabs.extend(practice_tab(l, &mut properties));
    tabs.push(controllers_tab(l));
    tabs.push(
        Horizontal::new(vec![
            TextDocumentView::new("report").with_origin(DOC_REPORT).into(),
            TextDocumentView::new("scenario").with_origin(DOC_SCENARIO).into(),
        ])
        .with_column_shares([0.65, 0.35])
        .with_name("Report")
        .into(),
    );
    let blueprint = Blueprint::new(Tabs::new(tabs))
        .with_auto_layout(false)
        .with_auto_views(false)
        .with_time_panel(
            TimePanel::new().with_timeline(SIM_TIME).with_state(rr::blueprint::components::PanelState::Collapsed),
        )
        .with_selection_panel(SelectionPanel::new().with_state(rr::blueprint::components::PanelState::Collapsed));
    Built { blueprint, properties }
}

/// The featured controllers in 3-D (every controller in a hidden view),
/// their end-effector error and the events log.
fn overview_tab(l: &Layout, properties: &mut Properties) -> ContainerLike {
    let featured = l.featured.join(", ");
    let r = &l.reference;
    let mut world = vec![format!("+ {REFERENCE_PATH}")];
    world.extend(l.featured.iter().map(|c| format!("+ world/{c}/**")));
    let view3d: ContainerLike = Spatial3DView::new(format!("3-D on {r}: reference path (black) and {featured}"))
        .with_origin("world")
        .with_contents(world)
        .into();
    properties.extend(eye_property(&view3d, l.eye));
    Horizontal::new(vec![
        view3d,
        Spatial3DView::new(format!("3-D on {r}: every controller"))
            .with_origin("world")
            .with_contents(["+ world/**"])
            .with_visible(false)
            .into(),
        Vertical::new(vec![
            TimeSeriesView::new(format!("end-effector error [mm] on {r}: {featured}"))
                .with_origin(format!("tracking/{EE_MM}"))
                .with_contents(l.featured.iter().map(|c| format!("+ {}", error_path(EE_MM, c))))
                .into(),
            TextLogView::new("events: threshold results and divergences").with_origin(EVENTS).into(),
        ])
        .with_row_shares([0.6, 0.4])
        .into(),
    ])
    .with_column_shares([0.55, 0.45])
    .with_name("Overview")
    .into()
}

/// The tracking error per joint of the featured controllers, and every controller's end-effector error.
fn tracking_tab(l: &Layout) -> ContainerLike {
    let r = &l.reference;
    let mut cells: Vec<ContainerLike> = l
        .joints
        .iter()
        .map(|j| {
            TimeSeriesView::new(format!("{j}: error q_des − q [rad] on {r}"))
                .with_origin(format!("tracking/{j}"))
                .with_contents(l.featured.iter().map(|c| format!("+ {}", error_path(j, c))))
                .into()
        })
        .collect();
    cells.push(
        TimeSeriesView::new(format!("end-effector error [mm] on {r}: every controller"))
            .with_origin(format!("tracking/{EE_MM}"))
            .with_contents(["+ $origin/**"])
            .into(),
    );
    Grid::new(cells).with_grid_columns(4).with_name("Tracking error").into()
}

/// The feedforward of the best learned model against the oracle's, per joint.
fn feedforward_tab(l: &Layout) -> Option<ContainerLike> {
    let b = l.best_learned.as_ref()?;
    let r = &l.reference;
    let has_oracle = l.controllers.iter().any(|c| c == "oracle");
    let against = if has_oracle { format!("{b} vs oracle") } else { b.clone() };
    let cells: Vec<ContainerLike> = l
        .joints
        .iter()
        .map(|j| {
            let mut c = vec![format!("+ {}", feedforward_path(j, b))];
            if has_oracle {
                c.push(format!("+ {}", feedforward_path(j, "oracle")));
            }
            TimeSeriesView::new(format!("{j}: u_ff [N m] on {r}, {against}"))
                .with_origin(format!("feedforward/{j}"))
                .with_contents(c)
                .into()
        })
        .collect();
    Some(Grid::new(cells).with_grid_columns(4).with_name("Feedforward").into())
}

/// Scatter plots of the held-out torques (static: they show on every
/// timeline), the best model's visible; the series over `sample` hidden.
fn offline_tab(l: &Layout, properties: &mut Properties) -> Option<ContainerLike> {
    if l.offline.is_empty() {
        return None;
    }
    let mut cells: Vec<ContainerLike> = Vec::new();
    for set in &l.offline {
        for (i, m) in set.models.iter().enumerate() {
            let best = if i == 0 { " (best nMSE)" } else { "" };
            let v: ContainerLike =
                Spatial2DView::new(format!("{}: {m}{best}, predicted ↑ vs true → torque ÷ std, per joint", set.label))
                    .with_origin(scatter_path(&set.source, m))
                    .with_contents(["+ $origin/**"])
                    .with_visible(i == 0)
                    .into();
            if let Some(path) = view_path(&v) {
                // the frame of the plot, its legend (left) and axis labels, a little margin
                let (lo, hi) = (-SCATTER_LIMIT as f64 - 0.4, SCATTER_LIMIT as f64 + 0.4);
                let range = re_sdk_types::datatypes::Range2D { x_range: [lo, hi].into(), y_range: [lo, hi].into() };
                properties.push((
                    path,
                    "VisualBounds2D",
                    Box::new(bp_archetypes::VisualBounds2D::new(bp_components::VisualBounds2D(range))),
                ));
            }
            cells.push(v);
        }
    }
    for set in &l.offline {
        for m in &set.models {
            cells.push(
                TimeSeriesView::new(format!(
                    "{}: {m}, true and predicted torque [N m] over the '{SAMPLE}' timeline (select it in the time panel)",
                    set.label
                ))
                .with_origin(format!("offline/{}/{m}", set.source))
                .with_contents(["+ $origin/**"])
                .with_visible(false)
                .into(),
            );
        }
    }
    Some(Horizontal::new(cells).with_name("Offline (held-out torques)").into())
}

/// The learning curve as a table (on every timeline), each model's practice
/// paths in 3-D (the best one's visible), the curve over `practice_run` hidden.
fn practice_tab(l: &Layout, properties: &mut Properties) -> Option<ContainerLike> {
    let p = l.practice.as_ref()?;
    let mut cells: Vec<ContainerLike> =
        vec![TextDocumentView::new("practice: the learning curve (mean over seeds)").with_origin(DOC_PRACTICE).into()];
    for m in &p.models {
        let mut c = Vec::new();
        // the recording's reference path is the first evaluation reference's
        if p.references.contains(&l.reference) {
            c.push(format!("+ {REFERENCE_PATH}"));
        }
        for k in 1..=p.runs {
            c.push(format!("+ practice/{m}/run_{k}/**"));
        }
        let v: ContainerLike = Spatial3DView::new(format!(
            "{m}: end-effector paths of its {} practice run(s) on {} (later runs darker), first seed",
            p.runs,
            p.references.join(", ")
        ))
        .with_origin("/")
        .with_contents(c)
        .with_visible(p.best.as_ref() == Some(m))
        .into();
        properties.extend(eye_property(&v, l.eye));
        cells.push(v);
    }
    cells.push(
        TimeSeriesView::new(format!(
            "learning curve: RMSE [rad] over the '{PRACTICE_RUN}' timeline (select it in the time panel)"
        ))
        .with_origin("practice")
        .with_contents(
            p.models.iter().flat_map(|m| [format!("+ practice/{m}/practised"), format!("+ practice/{m}/held_out")]),
        )
        .with_visible(false)
        .into(),
    );
    Some(Horizontal::new(cells).with_name("Practice").into())
}

/// A tab per controller: q with q_des, u_ff, u_fb, u.
fn controllers_tab(l: &Layout) -> ContainerLike {
    let r = &l.reference;
    let per: Vec<ContainerLike> = l
        .controllers
        .iter()
        .map(|c| {
            Grid::new(vec![
                TimeSeriesView::new(format!("{c} on {r}: q and q_des [rad]"))
                    .with_origin(format!("plots/{c}"))
                    .with_contents([format!("+ {}", series_path(c, "q")), format!("+ {Q_DES}")])
                    .into(),
                TimeSeriesView::new(format!("{c} on {r}: feedforward u_ff [N m]"))
                    .with_origin(series_path(c, "u_ff"))
                    .into(),
                TimeSeriesView::new(format!("{c} on {r}: feedback u_fb [N m]"))
                    .with_origin(series_path(c, "u_fb"))
                    .into(),
                TimeSeriesView::new(format!("{c} on {r}: command u [N m]")).with_origin(series_path(c, "u")).into(),
            ])
            .with_grid_columns(2)
            .with_name(c.clone())
            .into()
        })
        .collect();
    Tabs::new(per).with_name("Controllers").into()
}

fn on_sample(root: ContainerLike) -> Built {
    let blueprint = Blueprint::new(root)
        .with_auto_layout(false)
        .with_auto_views(false)
        .with_time_panel(TimePanel::new().with_timeline(SAMPLE))
        .with_selection_panel(SelectionPanel::new().with_state(rr::blueprint::components::PanelState::Collapsed));
    Built { blueprint, properties: Vec::new() }
}

/// The layout of a `harness generate --rrd` recording: the four signals over `sample`, and the scenario.
pub fn dataset() -> Built {
    let units = [("q", "rad"), ("qd", "rad/s"), ("qdd", "rad/s²"), ("tau", "N m")];
    let mut cells: Vec<ContainerLike> = units
        .iter()
        .map(|(s, u)| {
            TimeSeriesView::new(format!("generated data: {s} [{u}] per row")).with_origin(format!("data/{s}")).into()
        })
        .collect();
    cells.push(TextDocumentView::new("scenario").with_origin(DOC_SCENARIO).into());
    on_sample(Grid::new(cells).with_grid_columns(3).into())
}

/// The layout of a `harness sarcos --rrd` recording: per model, the scatter
/// plot and the true and predicted series of the first split's test rows.
pub fn sarcos(models: &[String]) -> Built {
    let tabs: Vec<ContainerLike> = models
        .iter()
        .map(|m| {
            Horizontal::new(vec![
                Spatial2DView::new(format!("SARCOS test rows: {m}, predicted ↑ vs true → torque ÷ std, per joint"))
                    .with_origin(scatter_path("sarcos", m))
                    .into(),
                TimeSeriesView::new(format!("SARCOS test rows: {m}, true and predicted torque [N m]"))
                    .with_origin(format!("offline/sarcos/{m}"))
                    .into(),
            ])
            .with_name(m.clone())
            .into()
        })
        .collect();
    on_sample(Tabs::new(tabs).into())
}
