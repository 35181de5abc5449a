//! Reading NumPy `.npy` arrays (format versions 1–3, little-endian f4/f8, C order) — how
//! samples from someone's PyTorch policy reach us.

use std::path::Path;

use crate::error::DataError;

/// A dense array read from `.npy`, converted to f32.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape.
    pub shape: Vec<usize>,
    /// Values in C order.
    pub data: Vec<f32>,
}

/// Reads a `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyArray, DataError> {
    let bytes = std::fs::read(path).map_err(|e| DataError::io(path, e))?;
    parse_npy(&bytes)
        .map_err(|(field, expected, found)| DataError::invalid(path, field, expected, found))
}

type ParseError = (&'static str, String, String);

fn parse_npy(bytes: &[u8]) -> Result<NpyArray, ParseError> {
    let bad =
        |field: &'static str, expected: &str, found: String| (field, expected.to_string(), found);
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(bad(
            "magic",
            "\\x93NUMPY (a .npy file)",
            format!("{} bytes without it", bytes.len()),
        ));
    }
    let (header_len, start) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(bad("version", "1, 2 or 3", v.to_string())),
    };
    let header = bytes
        .get(start..start + header_len)
        .ok_or_else(|| bad("header", "a complete header", "a truncated file".into()))?;
    let header = String::from_utf8_lossy(header);
    let field = |key: &str| -> Option<String> {
        let at = header.find(&format!("'{key}'"))? + key.len() + 2;
        let rest = header[at..].trim_start().strip_prefix(':')?.trim_start();
        let end = if rest.starts_with('(') {
            rest.find(')')? + 1
        } else {
            rest.find([',', '}'])?
        };
        Some(rest[..end].trim().to_string())
    };
    let descr = field("descr").ok_or_else(|| bad("descr", "a dtype", header.to_string()))?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    if field("fortran_order").as_deref() != Some("False") {
        return Err(bad(
            "fortran_order",
            "False (C order)",
            field("fortran_order").unwrap_or_default(),
        ));
    }
    let shape_text = field("shape").ok_or_else(|| bad("shape", "a tuple", header.to_string()))?;
    let shape: Vec<usize> = shape_text
        .trim_matches(|c| c == '(' || c == ')')
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>())
        .collect::<Result<_, _>>()
        .map_err(|_| bad("shape", "a tuple of sizes", shape_text.clone()))?;
    let count: usize = shape.iter().product();
    let body = &bytes[start + header_len..];
    let width = match descr {
        "<f4" => 4,
        "<f8" => 8,
        other => return Err(bad("descr", "'<f4' or '<f8'", format!("'{other}'"))),
    };
    if body.len() != count * width {
        return Err(bad(
            "data",
            &format!("{} bytes for shape {shape:?}", count * width),
            format!("{} bytes", body.len()),
        ));
    }
    let data = if width == 4 {
        body.chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect()
    } else {
        body.chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])) as f32)
            .collect()
    };
    Ok(NpyArray { shape, data })
}

/// Writes a little-endian f32 `.npy` (version 1), atomically.
pub fn write_npy(path: &Path, shape: &[usize], data: &[f32]) -> Result<(), DataError> {
    let shape_txt = match shape {
        [n] => format!("({n},)"),
        s => format!(
            "({})",
            s.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!("{{'descr': '<f4', 'fortran_order': False, 'shape': {shape_txt}, }}");
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let mut bytes = Vec::with_capacity(10 + header.len() + data.len() * 4);
    bytes.extend_from_slice(b"\x93NUMPY\x01\x00");
    bytes.extend_from_slice(&(header.len() as u16).to_le_bytes());
    bytes.extend_from_slice(header.as_bytes());
    for v in data {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    crate::write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        let data: Vec<f32> = (0..24).map(|i| i as f32 * 0.5).collect();
        write_npy(&p, &[2, 3, 4], &data).unwrap();
        let a = read_npy(&p).unwrap();
        assert_eq!(a.shape, vec![2, 3, 4]);
        assert_eq!(a.data, data);
        let mut bytes = std::fs::read(&p).unwrap();
        bytes.truncate(bytes.len() - 4);
        std::fs::write(&p, &bytes).unwrap();
        let err = read_npy(&p).unwrap_err().to_string();
        assert!(
            err.contains("a.npy") && err.contains("96 bytes") && err.contains("92 bytes"),
            "{err}"
        );
    }
}
