//! Weights in safetensors, named as the PyTorch state dict (`model.encoder.layers.0.linear1.weight`),
//! written atomically; loading checks every name and shape and says which one is wrong.

use std::collections::HashMap;
use std::path::Path;

use tch::nn::VarStore;
use tch::Tensor;

use crate::error::PolicyError;

/// Writes named tensors to `path` through a temporary sibling and a rename.
pub fn save_tensors(path: &Path, named: &[(String, Tensor)]) -> Result<(), PolicyError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| PolicyError::file(dir, e))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    // The extension must stay `.safetensors`: tch picks the format from it.
    let tmp = dir.join(format!(".{name}.tmp.safetensors"));
    Tensor::write_safetensors(named, &tmp).map_err(|e| PolicyError::file(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| PolicyError::file(path, e))
}

/// Every variable of the store (trainable or not), sorted by name.
pub fn named_variables(vs: &VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Saves the store's variables.
pub fn save_weights(vs: &VarStore, path: &Path) -> Result<(), PolicyError> {
    save_tensors(path, &named_variables(vs))
}

/// Reads a safetensors file into a map.
pub fn read_tensors(path: &Path) -> Result<HashMap<String, Tensor>, PolicyError> {
    if !path.is_file() {
        return Err(PolicyError::file(path, "not found"));
    }
    Ok(Tensor::read_safetensors(path)
        .map_err(|e| PolicyError::file(path, format!("not a safetensors file: {e}")))?
        .into_iter()
        .collect())
}

/// Loads every variable of `vs` from `path`; extra tensors in the file are ignored (a LeRobot
/// checkpoint may carry more, e.g. normalisation buffers of older versions).
pub fn load_weights(vs: &mut VarStore, path: &Path) -> Result<(), PolicyError> {
    let file = read_tensors(path)?;
    let _guard = tch::no_grad_guard();
    for (name, mut var) in named_variables(vs) {
        let src = file.get(&name).ok_or_else(|| {
            PolicyError::file(
                path,
                format!("tensor `{name}`: expected by the model's configuration, not in the file"),
            )
        })?;
        if src.size() != var.size() {
            return Err(PolicyError::file(
                path,
                format!(
                    "tensor `{name}`: expected shape {:?}, found {:?}",
                    var.size(),
                    src.size()
                ),
            ));
        }
        var.copy_(&src.to_kind(var.kind()));
    }
    Ok(())
}
