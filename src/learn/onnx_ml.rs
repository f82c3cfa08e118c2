//! The `ai.onnx.ml` operators harness runs, and a check that names the ones
//! it does not.
//!
//! scikit-learn pipelines converted by skl2onnx carry operators of the
//! `ai.onnx.ml` domain: every scaler (`StandardScaler`, `MinMaxScaler`,
//! `MaxAbsScaler`, `RobustScaler`) becomes a `Scaler` node, `Normalizer` a
//! `Normalizer`, linear models (`LinearRegression`, `Ridge`, `Lasso`, ...) a
//! `LinearRegressor`. tract runs the last two; `Scaler` is defined here, as
//! the ONNX-ML specification states it: Y = (X − offset) · scale, per column
//! (an `offset` or `scale` of one value applies to every column), as float32.
//! Every other operator of that domain (`SVMRegressor` of an SVR,
//! `TreeEnsembleRegressor` of trees and forests, `Imputer`, ...) is refused
//! when the file is read, with an error naming the operator and the node,
//! before tract's own message (which names only the first node it fails on).

use tract_onnx::model::ParsingContext;
use tract_onnx::pb::NodeProto;
use tract_onnx::tract_hir::internal::*;

/// The domain of the ONNX-ML operators.
pub const ML_DOMAIN: &str = "ai.onnx.ml";

/// The `ai.onnx.ml` operators harness runs (Scaler here, the others tract's).
pub const SUPPORTED: [&str; 3] = ["Scaler", "Normalizer", "LinearRegressor"];

/// tract's ONNX loader with the operators of this module registered. The
/// shapes a file annotates its inner tensors with (`value_info`) are not
/// read: torch.onnx.export's default exporter annotates them with the batch
/// symbol it was given, which a plan for one row would contradict; tract
/// infers every inner shape itself.
pub fn loader() -> tract_onnx::Onnx {
    let mut onnx = tract_onnx::onnx().with_ignore_value_info(true);
    onnx.op_register.insert("Scaler", scaler);
    onnx
}

/// The model in `bytes`, read from `path`: weights the file keeps outside
/// its graph (ONNX external data, as torch.onnx.export's default exporter
/// writes them, `<file>.onnx.data`) are read from beside `path`.
pub fn model_for_bytes(bytes: &[u8], path: &std::path::Path) -> TractResult<InferenceModel> {
    let onnx = loader();
    let proto = onnx.proto_model_for_read(&mut &bytes[..])?;
    let r = onnx.parse(&proto, path.parent().and_then(|d| d.to_str()))?;
    if !r.unresolved_inputs.is_empty() {
        bail!("the graph's inputs {:?} are not resolved", r.unresolved_inputs);
    }
    Ok(r.model)
}

/// The `ai.onnx.ml` nodes of the file's graph (subgraphs included) that
/// harness does not run: (operator, node name), in graph order. An error if
/// the bytes are not an ONNX model.
pub fn unsupported(bytes: &[u8]) -> TractResult<Vec<(String, String)>> {
    let proto = tract_onnx::onnx().proto_model_for_read(&mut &bytes[..])?;
    let mut out = Vec::new();
    if let Some(g) = &proto.graph {
        walk(g, &mut out);
    }
    Ok(out)
}

fn walk(g: &tract_onnx::pb::GraphProto, out: &mut Vec<(String, String)>) {
    for n in &g.node {
        if n.domain == ML_DOMAIN && !SUPPORTED.contains(&n.op_type.as_str()) {
            out.push((n.op_type.clone(), n.name.clone()));
        }
        for a in &n.attribute {
            if let Some(sub) = &a.g {
                walk(sub, out);
            }
            for sub in &a.graphs {
                walk(sub, out);
            }
        }
    }
}

/// The ONNX-ML `Scaler`: Y = (X − offset) · scale along the last axis.
#[derive(Debug, Clone, Hash, PartialEq, Eq)]
struct Scaler {
    offset: Arc<Tensor>,
    scale: Arc<Tensor>,
}

fn scaler(_ctx: &ParsingContext, node: &NodeProto) -> TractResult<(Box<dyn InferenceOp>, Vec<String>)> {
    let offset: Vec<f32> = node.get_attr_opt_vec("offset")?.unwrap_or_else(|| vec![0.0]);
    let scale: Vec<f32> = node.get_attr_opt_vec("scale")?.unwrap_or_else(|| vec![1.0]);
    node.expect(!offset.is_empty() && !scale.is_empty(), "offset and scale are not empty")?;
    node.expect(
        offset.len() == 1 || scale.len() == 1 || offset.len() == scale.len(),
        "offset and scale have one value or one per column",
    )?;
    Ok((expand(Scaler { offset: rctensor1(&offset), scale: rctensor1(&scale) }), vec![]))
}

impl Expansion for Scaler {
    fn name(&self) -> StaticName {
        "Scaler".into()
    }

    fn rules<'r, 'p: 'r, 's: 'r>(
        &'s self,
        s: &mut Solver<'r>,
        inputs: &'p [TensorProxy],
        outputs: &'p [TensorProxy],
    ) -> InferenceResult {
        check_input_arity(inputs, 1)?;
        check_output_arity(outputs, 1)?;
        s.equals(&outputs[0].datum_type, DatumType::F32)?;
        s.equals(&inputs[0].shape, &outputs[0].shape)?;
        Ok(())
    }

    fn wire(&self, prefix: &str, model: &mut TypedModel, inputs: &[OutletId]) -> TractResult<TVec<OutletId>> {
        let mut x = inputs[0];
        let fact = model.outlet_fact(x)?.clone();
        ensure!(fact.rank() >= 1, "Scaler expects an input of rank 1 or more");
        let columns = fact.shape[fact.rank() - 1].clone();
        for (what, t) in [("offset", &self.offset), ("scale", &self.scale)] {
            let n = t.len();
            if let Ok(c) = columns.to_usize() {
                ensure!(n == 1 || n == c, "Scaler: {n} values of {what} for an input of {c} columns");
            }
        }
        if fact.datum_type != f32::datum_type() {
            x = model.wire_node(format!("{prefix}.to_f32"), tract_core::ops::cast::cast(f32::datum_type()), &[x])?[0];
        }
        // both constants as [1, ..., 1, C] so they broadcast along the last axis
        let shaped = |t: &Arc<Tensor>| -> TractResult<Arc<Tensor>> {
            let mut shape = vec![1; fact.rank()];
            shape[fact.rank() - 1] = t.len();
            Ok(t.as_ref().clone().into_shape(&shape)?.into_arc_tensor())
        };
        let offset = model.add_const(format!("{prefix}.offset"), shaped(&self.offset)?)?;
        let scale = model.add_const(format!("{prefix}.scale"), shaped(&self.scale)?)?;
        let centred = model.wire_node(format!("{prefix}.sub"), tract_core::ops::math::sub(), &[x, offset])?[0];
        model.wire_node(format!("{prefix}.mul"), tract_core::ops::math::mul(), &[centred, scale])
    }

    fn nboutputs(&self) -> TractResult<usize> {
        Ok(1)
    }
}
