//! Snapshots of a module's parameters as plain numbers, keyed by path (checkpoints).

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::tensor::{Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// One parameter tensor: its path in the module tree, shape and values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedTensor {
    pub name: String,
    pub shape: Vec<usize>,
    pub values: Vec<f32>,
}

/// Why a snapshot does not fit a module.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SnapshotError {
    #[error("the checkpoint has {found} parameter tensors, the model has {expected}")]
    Count { expected: usize, found: usize },
    #[error(
        "parameter `{name}` has shape {found:?} in the checkpoint but {expected:?} in the model (was it written for another environment or network size?)"
    )]
    Shape {
        name: String,
        expected: Vec<usize>,
        found: Vec<usize>,
    },
    #[error("parameter {index} is `{found}` in the checkpoint but `{expected}` in the model")]
    Name {
        index: usize,
        expected: String,
        found: String,
    },
}

#[derive(Default)]
struct Collect {
    path: Vec<String>,
    out: Vec<NamedTensor>,
}

impl ModuleVisitor for Collect {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        self.out.push(NamedTensor {
            name: self.path.join("."),
            shape: t.shape().to_vec(),
            values: sa_core::nn::to_vec(t),
        });
    }
}

/// Every float parameter of `module`, in visit order.
pub fn snapshot<M: Module>(module: &M) -> Vec<NamedTensor> {
    let mut c = Collect::default();
    module.visit(&mut c);
    c.out
}

/// Check that `snap` fits `module` (same count, names and shapes).
pub fn check_snapshot<M: Module>(module: &M, snap: &[NamedTensor]) -> Result<(), SnapshotError> {
    let mine = shapes(module);
    if mine.len() != snap.len() {
        return Err(SnapshotError::Count {
            expected: mine.len(),
            found: snap.len(),
        });
    }
    for (index, ((name, shape), t)) in mine.iter().zip(snap).enumerate() {
        if *name != t.name {
            return Err(SnapshotError::Name {
                index,
                expected: name.clone(),
                found: t.name.clone(),
            });
        }
        if *shape != t.shape || t.values.len() != shape.iter().product::<usize>() {
            return Err(SnapshotError::Shape {
                name: name.clone(),
                expected: shape.clone(),
                found: t.shape.clone(),
            });
        }
    }
    Ok(())
}

#[derive(Default)]
struct Shapes {
    path: Vec<String>,
    out: Vec<(String, Vec<usize>)>,
}

impl ModuleVisitor for Shapes {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }
    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.out.push((self.path.join("."), param.shape().to_vec()));
    }
}

fn shapes<M: Module>(module: &M) -> Vec<(String, Vec<usize>)> {
    let mut s = Shapes::default();
    module.visit(&mut s);
    s.out
}

struct Load<'a> {
    snap: &'a [NamedTensor],
    index: usize,
}

impl ModuleMapper for Load<'_> {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let t = &self.snap[self.index];
        self.index += 1;
        let (id, tensor, mapper) = param.consume();
        let device = tensor.device();
        let require_grad = tensor.is_require_grad();
        let shape: [usize; D] = std::array::from_fn(|i| t.shape[i]);
        let mut value: Tensor<D> =
            Tensor::from_data(TensorData::new(t.values.clone(), shape), &device);
        if require_grad {
            value = value.require_grad();
        }
        Param::from_mapped_value(id, value, mapper)
    }
}

/// Replace every parameter of `module` with the snapshot's values (checked first).
pub fn load_snapshot<M: Module>(module: M, snap: &[NamedTensor]) -> Result<M, SnapshotError> {
    check_snapshot(&module, snap)?;
    Ok(module.map(&mut Load { snap, index: 0 }))
}

/// The ids of every float parameter of `module` (for [`crate::Learner::freeze`]).
pub fn param_ids<M: Module>(module: &M) -> Vec<burn::module::ParamId> {
    struct Ids(Vec<burn::module::ParamId>);
    impl ModuleVisitor for Ids {
        fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
            self.0.push(param.id);
        }
    }
    let mut ids = Ids(Vec::new());
    module.visit(&mut ids);
    ids.0
}
