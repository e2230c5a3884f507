//! The `.npy` codec (NumPy format 1.0, little-endian) of the feature matrix.

/// The shape and data of a little-endian f32 `.npy` in C order (what [`npy_f32`] and numpy
/// write), or what is wrong with it.
pub fn read_npy_f32(bytes: &[u8]) -> Result<(Vec<usize>, Vec<f32>), String> {
    read_npy(bytes, "<f4", f32::from_le_bytes)
}

/// As [`read_npy_f32`], for little-endian i64 (numpy's default integers: the trainer's
/// neighbour indices).
pub fn read_npy_i64(bytes: &[u8]) -> Result<(Vec<usize>, Vec<i64>), String> {
    read_npy(bytes, "<i8", i64::from_le_bytes)
}

/// An `.npy` of `W`-byte elements `descr`, each read by `from`.
fn read_npy<T, const W: usize>(
    bytes: &[u8],
    descr: &str,
    from: fn([u8; W]) -> T,
) -> Result<(Vec<usize>, Vec<T>), String> {
    let (shape, body) = npy_body(bytes, descr)?;
    let data = body
        .chunks_exact(W)
        .map(|c| from(c.try_into().expect("W bytes")))
        .collect();
    Ok((shape, data))
}

/// An `.npy`'s shape and data bytes, checked to be `descr` in C order.
fn npy_body<'a>(bytes: &'a [u8], descr: &str) -> Result<(Vec<usize>, &'a [u8]), String> {
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err("not an .npy file".into());
    }
    let len = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    let header = bytes
        .get(10..10 + len)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or("truncated or non-UTF-8 header")?;
    if !header.contains(&format!("'{descr}'")) || !header.contains("'fortran_order': False") {
        return Err(format!("not {descr} in C order: {header}"));
    }
    let shape: Vec<usize> = header
        .split("'shape': (")
        .nth(1)
        .and_then(|r| r.split(')').next())
        .ok_or("no shape")?
        .split(',')
        .filter(|x| !x.trim().is_empty())
        .map(|x| x.trim().parse().map_err(|_| format!("bad shape {x:?}")))
        .collect::<Result<_, _>>()?;
    let body = &bytes[10 + len..];
    let size = descr[2..].parse::<usize>().expect("a byte width");
    let n: usize = shape.iter().product();
    if body.len() != size * n {
        return Err(format!("{} data bytes for shape {shape:?}", body.len()));
    }
    Ok((shape, body))
}

/// The `.npy` (format 1.0) bytes of a row-major little-endian f32 matrix.
pub fn npy_f32(rows: usize, cols: usize, data: &[f32]) -> Vec<u8> {
    assert_eq!(rows * cols, data.len());
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' must be a multiple of 64.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut out = Vec::with_capacity(10 + header.len() + data.len() * 4);
    out.extend_from_slice(b"\x93NUMPY\x01\x00");
    out.extend_from_slice(&(header.len() as u16).to_le_bytes());
    out.extend_from_slice(header.as_bytes());
    for v in data {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn npy_header_is_aligned() {
        let b = npy_f32(2, 3, &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        let hlen = u16::from_le_bytes([b[8], b[9]]) as usize;
        assert_eq!((10 + hlen) % 64, 0);
        assert!(
            std::str::from_utf8(&b[10..10 + hlen])
                .unwrap()
                .contains("'shape': (2, 3)")
        );
        assert_eq!(b.len(), 10 + hlen + 24);
        assert_eq!(
            f32::from_le_bytes(b[10 + hlen..14 + hlen].try_into().unwrap()),
            1.0
        );
        assert_eq!(
            read_npy_f32(&b),
            Ok((vec![2, 3], vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]))
        );
        let data = [1.0, -2.5, f32::MIN_POSITIVE, 4.0, 5.0, 6.0];
        assert_eq!(read_npy_f32(&npy_f32(3, 2, &data)).unwrap().1, data);
        // numpy's int64, as `np.save(f, np.array([[7, -1]]))` writes it.
        let mut i = b"\x93NUMPY\x01\x00".to_vec();
        let h = "{'descr': '<i8', 'fortran_order': False, 'shape': (1, 2), }";
        i.extend((h.len() as u16).to_le_bytes());
        i.extend(h.as_bytes());
        i.extend(7i64.to_le_bytes());
        i.extend((-1i64).to_le_bytes());
        assert_eq!(read_npy_i64(&i), Ok((vec![1, 2], vec![7, -1])));
        assert!(read_npy_i64(&b).is_err(), "f32 is not i64");
        assert!(read_npy_f32(&b[..b.len() - 1]).is_err());
        assert!(read_npy_f32(b"junk").is_err());
    }
}
