//! NumPy `.npy` arrays of numbers: what the depth reader and the intrinsics reader share.
//!
//! Reads `float32`, `float64` and `uint16` arrays of either byte order and either memory
//! order (C or Fortran) into row-major `f64` values with their shape. Pickled object arrays,
//! structured arrays and other element types are refused with a message naming the file.
//!
//! ```
//! use dcirnet::io::npy::{read_npy, write_npy_f32, NpyDtype};
//!
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("a.npy");
//! write_npy_f32(&path, &[2, 3], &[0.0, 1.0, 2.0, 3.0, 4.0, 5.0], &[]).unwrap();
//! let a = read_npy(&path).unwrap();
//! assert_eq!(a.shape, [2, 3]);
//! assert_eq!(a.dtype, NpyDtype::F32);
//! assert_eq!(a.data[4], 4.0);
//! ```

use crate::error::{Error, Result};
use crate::io::atomic::write_atomic;
use std::path::Path;

/// The element types dcirnet reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NpyDtype {
    /// `float32` (`<f4`, `>f4`).
    F32,
    /// `float64` (`<f8`, `>f8`).
    F64,
    /// `uint16` (`<u2`, `>u2`): raw sensor units.
    U16,
}

/// A decoded array: `data` in C (row-major) order whatever the file's order.
#[derive(Clone, Debug)]
pub struct NpyArray {
    /// The shape, outermost first.
    pub shape: Vec<usize>,
    /// The stored element type.
    pub dtype: NpyDtype,
    /// The values, converted to `f64` (exactly for all three types).
    pub data: Vec<f64>,
}

/// Reads a `.npy` file. Errors name the file and say what is wrong (not a .npy file, an element
/// type other than f32/f64/u16, truncated data).
pub fn read_npy(path: &Path) -> Result<NpyArray> {
    use npyz::{TypeChar, TypeStr};
    let err = |reason: String| Error::file(path, reason);
    let bytes = std::fs::read(path).map_err(|e| err(io_reason(&e)))?;
    if !bytes.starts_with(b"\x93NUMPY") {
        return Err(err("not a .npy file (no \\x93NUMPY magic)".into()));
    }
    let npy = npyz::NpyFile::new(&bytes[..])
        .map_err(|e| err(format!("not a readable .npy file: {e}")))?;
    let dtype = npy.dtype();
    let ts: TypeStr = match &dtype {
        npyz::DType::Plain(ts) => ts.clone(),
        other => {
            return Err(err(format!(
                "structured or nested dtype {}; expected float32, float64 or uint16",
                other.descr()
            )))
        }
    };
    let kind = match (ts.type_char(), ts.size_field()) {
        (TypeChar::Float, 4) => NpyDtype::F32,
        (TypeChar::Float, 8) => NpyDtype::F64,
        (TypeChar::Uint, 2) => NpyDtype::U16,
        _ => {
            return Err(err(format!(
                "dtype {ts}; expected float32, float64 or uint16"
            )))
        }
    };
    let shape: Vec<usize> = npy.shape().iter().map(|&d| d as usize).collect();
    let fortran = npy.order() == npyz::Order::Fortran;
    let truncated = |e: std::io::Error| err(format!("truncated or corrupt data: {e}"));
    let mut data: Vec<f64> = match kind {
        NpyDtype::F32 => npy
            .into_vec::<f32>()
            .map_err(truncated)?
            .into_iter()
            .map(f64::from)
            .collect(),
        NpyDtype::F64 => npy.into_vec::<f64>().map_err(truncated)?,
        NpyDtype::U16 => npy
            .into_vec::<u16>()
            .map_err(truncated)?
            .into_iter()
            .map(f64::from)
            .collect(),
    };
    let expected: usize = shape.iter().product();
    if data.len() != expected {
        return Err(err(format!("{} values for shape {shape:?}", data.len())));
    }
    if fortran && shape.len() > 1 {
        data = fortran_to_c(&data, &shape);
    }
    Ok(NpyArray {
        shape,
        dtype: kind,
        data,
    })
}

/// Column-major (Fortran) order to row-major, for any rank.
fn fortran_to_c(data: &[f64], shape: &[usize]) -> Vec<f64> {
    let rank = shape.len();
    let mut out = vec![0.0; data.len()];
    let mut idx = vec![0usize; rank];
    for (c_pos, slot) in out.iter_mut().enumerate() {
        // idx = multi-index of c_pos in C order.
        let mut rem = c_pos;
        for d in (0..rank).rev() {
            idx[d] = rem % shape[d];
            rem /= shape[d];
        }
        // Fortran offset: first index fastest.
        let mut f = 0;
        for d in (0..rank).rev() {
            f = f * shape[d] + idx[d];
        }
        *slot = data[f];
    }
    out
}

/// Writes a little-endian C-order `float32` array atomically (for tests and tools; dcirnet's
/// own outputs are EXR).
pub fn write_npy_f32(path: &Path, shape: &[u64], data: &[f32], inputs: &[&Path]) -> Result<()> {
    let n: u64 = shape.iter().product();
    if n as usize != data.len() {
        return Err(Error::Shape(format!(
            "{} values for an array of shape {shape:?}",
            data.len()
        )));
    }
    use npyz::WriterBuilder;
    write_atomic(path, inputs, |w| {
        let mut npy = npyz::WriteOptions::new()
            .default_dtype()
            .shape(shape)
            .writer(w)
            .begin_nd()?;
        npy.extend(data.iter().copied())?;
        npy.finish()?;
        Ok(())
    })
}

/// The reason of an `std::io::Error` on opening a file, worded for users.
pub(crate) fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::IsADirectory => "is a directory".into(),
        _ => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A .npy file with the given header dict and payload, written by hand.
    pub(crate) fn raw_npy(dict: &str, payload: &[u8]) -> Vec<u8> {
        let mut header = dict.to_string();
        let unpadded = 10 + header.len() + 1;
        header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
        header.push('\n');
        let mut out = b"\x93NUMPY\x01\x00".to_vec();
        out.extend_from_slice(&(header.len() as u16).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(payload);
        out
    }

    #[test]
    fn dtypes_orders_and_endianness() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.npy");
        // 2×3 big-endian f8 in Fortran order: memory holds columns (0,3),(1,4),(2,5).
        let vals = [0.0f64, 3.0, 1.0, 4.0, 2.0, 5.0];
        let payload: Vec<u8> = vals.iter().flat_map(|v| v.to_be_bytes()).collect();
        std::fs::write(
            &p,
            raw_npy(
                "{'descr': '>f8', 'fortran_order': True, 'shape': (2, 3), }",
                &payload,
            ),
        )
        .unwrap();
        let a = read_npy(&p).unwrap();
        assert_eq!(a.shape, [2, 3]);
        assert_eq!(a.dtype, NpyDtype::F64);
        assert_eq!(a.data, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);

        let payload: Vec<u8> = [1u16, 65535].iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(
            &p,
            raw_npy(
                "{'descr': '<u2', 'fortran_order': False, 'shape': (1, 2), }",
                &payload,
            ),
        )
        .unwrap();
        let a = read_npy(&p).unwrap();
        assert_eq!(a.dtype, NpyDtype::U16);
        assert_eq!(a.data, [1.0, 65535.0]);
    }

    #[test]
    fn refusals() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.npy");
        std::fs::write(&p, b"PK\x03\x04 zip, not npy").unwrap();
        let e = read_npy(&p).unwrap_err().to_string();
        assert!(e.contains("bad.npy: not a .npy file"), "{e}");

        let payload = [0u8; 8];
        std::fs::write(
            &p,
            raw_npy(
                "{'descr': '<i8', 'fortran_order': False, 'shape': (1,), }",
                &payload,
            ),
        )
        .unwrap();
        let e = read_npy(&p).unwrap_err().to_string();
        assert!(
            e.contains("dtype <i8; expected float32, float64 or uint16"),
            "{e}"
        );

        // Truncated: header says 4 values, 2 present.
        let payload: Vec<u8> = [1.0f32, 2.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        std::fs::write(
            &p,
            raw_npy(
                "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2), }",
                &payload,
            ),
        )
        .unwrap();
        let e = read_npy(&p).unwrap_err().to_string();
        assert!(e.contains("bad.npy: truncated"), "{e}");

        let e = read_npy(&dir.path().join("none.npy"))
            .unwrap_err()
            .to_string();
        assert!(e.ends_with("none.npy: no such file"), "{e}");
    }

    #[test]
    fn write_then_read() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("w.npy");
        write_npy_f32(
            &p,
            &[3, 3],
            &[1.0, 0.0, 2.0, 0.0, 3.0, 4.0, 0.0, 0.0, 1.0],
            &[],
        )
        .unwrap();
        let a = read_npy(&p).unwrap();
        assert_eq!(a.shape, [3, 3]);
        assert_eq!(a.data[5], 4.0);
        assert!(write_npy_f32(&p, &[2, 2], &[1.0], &[]).is_err());
    }
}
