//! Reading and writing NumPy `.npy` files (format version 1.0, little-endian, C order) for the
//! element types the datasets use.

use crate::error::{Result, SimError};
use std::path::Path;

/// An element type that can be stored in a `.npy` file.
pub trait NpyElement: Copy {
    /// NumPy dtype descriptor, e.g. `<f4`.
    const DESCR: &'static str;
    /// Size in bytes.
    const SIZE: usize;
    /// Appends the little-endian bytes of `self`.
    fn put(self, out: &mut Vec<u8>);
    /// Reads one value from exactly `SIZE` little-endian bytes.
    fn get(bytes: &[u8]) -> Self;
}

macro_rules! element {
    ($t:ty, $descr:expr) => {
        impl NpyElement for $t {
            const DESCR: &'static str = $descr;
            const SIZE: usize = std::mem::size_of::<$t>();
            fn put(self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(bytes: &[u8]) -> Self {
                <$t>::from_le_bytes(bytes.try_into().expect("slice of element size"))
            }
        }
    };
}
element!(f32, "<f4");
element!(f64, "<f8");
element!(i64, "<i8");

/// A dense array: shape and row-major data.
#[derive(Clone, Debug, PartialEq)]
pub struct NdArray<T> {
    /// Extent of every axis.
    pub shape: Vec<usize>,
    /// Elements in C order.
    pub data: Vec<T>,
}

/// Encodes `array` as the bytes of a `.npy` file.
pub fn encode<T: NpyElement>(array: &NdArray<T>) -> Vec<u8> {
    let shape = match array.shape.len() {
        1 => format!("({},)", array.shape[0]),
        _ => format!(
            "({})",
            array
                .shape
                .iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut header = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {}, }}",
        T::DESCR,
        shape
    );
    // Pad so that the data starts at a multiple of 64 bytes; the header ends with a newline.
    let unpadded = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - unpadded % 64) % 64));
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + array.data.len() * T::SIZE);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in &array.data {
        v.put(&mut out);
    }
    out
}

fn header_value<'a>(header: &'a str, key: &str) -> Option<&'a str> {
    let start = header.find(&format!("'{key}'"))? + key.len() + 2;
    let rest = header[start..].trim_start().strip_prefix(':')?.trim_start();
    if let Some(r) = rest.strip_prefix('(') {
        Some(&r[..r.find(')')?])
    } else {
        let end = rest.find([',', '}']).unwrap_or(rest.len());
        Some(rest[..end].trim())
    }
}

/// Decodes `.npy` bytes, checking the dtype; `path` names the file in errors.
pub fn decode<T: NpyElement>(bytes: &[u8], path: &Path) -> Result<NdArray<T>> {
    let err = |message: String| SimError::Npy {
        path: path.to_path_buf(),
        message,
    };
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(err("not a .npy file (bad magic)".into()));
    }
    let (header_len, offset) = match bytes[6] {
        1 => (u16::from_le_bytes([bytes[8], bytes[9]]) as usize, 10),
        2 | 3 if bytes.len() >= 12 => (
            u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize,
            12,
        ),
        v => return Err(err(format!("unsupported .npy version {v}"))),
    };
    let header = bytes
        .get(offset..offset + header_len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(|| err("truncated or non-UTF-8 header".into()))?;
    let descr = header_value(header, "descr").ok_or_else(|| err("header lacks 'descr'".into()))?;
    let descr = descr.trim_matches(|c| c == '\'' || c == '"');
    if descr != T::DESCR {
        return Err(err(format!("dtype {descr}, expected {}", T::DESCR)));
    }
    if header_value(header, "fortran_order") != Some("False") {
        return Err(err("only C-order arrays are supported".into()));
    }
    let shape_text =
        header_value(header, "shape").ok_or_else(|| err("header lacks 'shape'".into()))?;
    let shape = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<usize>()
                .map_err(|_| err(format!("bad shape ({shape_text})")))
        })
        .collect::<Result<Vec<_>>>()?;
    let count: usize = shape.iter().product();
    let body = &bytes[offset + header_len..];
    if body.len() != count * T::SIZE {
        return Err(err(format!(
            "shape {shape:?} needs {} bytes of data, file has {}",
            count * T::SIZE,
            body.len()
        )));
    }
    let data = body.chunks_exact(T::SIZE).map(T::get).collect();
    Ok(NdArray { shape, data })
}

/// Reads a `.npy` file of element type `T`.
pub fn read<T: NpyElement>(path: &Path) -> Result<NdArray<T>> {
    let bytes = std::fs::read(path).map_err(|e| SimError::io(path, e))?;
    decode(&bytes, path)
}

/// Reads a `.npy` file and checks its shape; `None` in `expected` accepts any extent.
pub fn read_shaped<T: NpyElement>(path: &Path, expected: &[Option<usize>]) -> Result<NdArray<T>> {
    let array = read::<T>(path)?;
    let ok = array.shape.len() == expected.len()
        && array
            .shape
            .iter()
            .zip(expected)
            .all(|(d, e)| e.is_none_or(|e| e == *d));
    if !ok {
        let want: Vec<String> = expected
            .iter()
            .map(|e| e.map_or("N".to_string(), |v| v.to_string()))
            .collect();
        return Err(SimError::Npy {
            path: path.to_path_buf(),
            message: format!("shape {:?}, expected ({})", array.shape, want.join(", ")),
        });
    }
    Ok(array)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_rejects_bad_files() {
        let a = NdArray {
            shape: vec![2, 3],
            data: vec![1.0f32, 2.0, 3.0, 4.0, 5.0, -6.5],
        };
        let bytes = encode(&a);
        assert_eq!(
            (10 + u16::from_le_bytes([bytes[8], bytes[9]]) as usize) % 64,
            0
        );
        let p = Path::new("a.npy");
        assert_eq!(decode::<f32>(&bytes, p).unwrap(), a);
        assert!(
            decode::<f64>(&bytes, p)
                .unwrap_err()
                .to_string()
                .contains("dtype <f4")
        );
        assert!(decode::<f32>(&bytes[..bytes.len() - 1], p).is_err());
        assert!(decode::<f32>(b"junk", p).is_err());
        let v = NdArray {
            shape: vec![3],
            data: vec![1i64, -2, 3],
        };
        assert_eq!(decode::<i64>(&encode(&v), p).unwrap(), v);
    }
}
