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
    // Written from host memory whatever the device (a shallow handle for CPU tensors).
    let host: Vec<(String, Tensor)> = named
        .iter()
        .map(|(n, t)| (n.clone(), t.to_device(tch::Device::Cpu)))
        .collect();
    Tensor::write_safetensors(&host, &tmp).map_err(|e| PolicyError::file(&tmp, e))?;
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
    for (name, var) in named_variables(vs) {
        copy_checked(
            path,
            &name,
            &var,
            file.get(&name),
            "expected by the model's configuration, not in the file",
        )?;
    }
    Ok(())
}

/// Copies `src` (tensor `name` of file `path`) into `dst` after checking its shape; `missing`
/// says what was expected when the file lacks it. Callers hold a no-grad guard.
pub(crate) fn copy_checked(
    path: &Path,
    name: &str,
    dst: &Tensor,
    src: Option<&Tensor>,
    missing: &str,
) -> Result<(), PolicyError> {
    let src = src.ok_or_else(|| PolicyError::file(path, format!("tensor `{name}`: {missing}")))?;
    if src.size() != dst.size() {
        return Err(PolicyError::file(
            path,
            format!(
                "tensor `{name}`: expected shape {:?}, found {:?}",
                dst.size(),
                src.size()
            ),
        ));
    }
    dst.shallow_clone().copy_(&src.to_kind(dst.kind()));
    Ok(())
}
