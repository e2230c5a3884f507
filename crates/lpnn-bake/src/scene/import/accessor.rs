//! Reading accessors by hand: every component type (for `KHR_mesh_quantization`), normalised
//! integers, strides, sparse substitution, and bounds checked against the buffer view, so that a
//! bad file gives an error naming the accessor instead of a panic.

use super::Ctx;
use super::error::{ImportError, Part};
use gltf::accessor::{DataType, Dimensions};

fn component_size(t: DataType) -> usize {
    match t {
        DataType::I8 | DataType::U8 => 1,
        DataType::I16 | DataType::U16 => 2,
        DataType::U32 | DataType::F32 => 4,
    }
}

fn component(b: &[u8], t: DataType, normalized: bool) -> f32 {
    match t {
        DataType::I8 => {
            let x = b[0] as i8 as f32;
            if normalized { (x / 127.0).max(-1.0) } else { x }
        }
        DataType::U8 => {
            let x = b[0] as f32;
            if normalized { x / 255.0 } else { x }
        }
        DataType::I16 => {
            let x = i16::from_le_bytes([b[0], b[1]]) as f32;
            if normalized {
                (x / 32767.0).max(-1.0)
            } else {
                x
            }
        }
        DataType::U16 => {
            let x = u16::from_le_bytes([b[0], b[1]]) as f32;
            if normalized { x / 65535.0 } else { x }
        }
        DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
        DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
    }
}

fn unsigned(b: &[u8], t: DataType) -> u32 {
    match t {
        DataType::U8 => b[0] as u32,
        DataType::U16 => u16::from_le_bytes([b[0], b[1]]) as u32,
        _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
    }
}

/// The bytes of buffer view `view` and the element stride, after checking that `count`
/// elements of `elem` bytes starting at `offset` lie inside it.
fn checked_view<'a>(
    ctx: &'a Ctx,
    part: &Part,
    view: &gltf::buffer::View,
    offset: usize,
    count: usize,
    elem: usize,
) -> Result<(&'a [u8], usize), ImportError> {
    let bytes = ctx.view_bytes(view.index())?;
    let stride = view.stride().unwrap_or(elem);
    if stride < elem {
        return Err(ctx.err(
            part.clone(),
            format!("byteStride {stride} is smaller than an element ({elem} bytes)"),
        ));
    }
    let end = match count {
        0 => Some(offset),
        _ => stride
            .checked_mul(count - 1)
            .and_then(|x| x.checked_add(offset))
            .and_then(|x| x.checked_add(elem)),
    };
    match end {
        Some(end) if end <= bytes.len() => Ok((bytes, stride)),
        _ => Err(ctx.err(
            part.clone(),
            format!(
                "{count} elements of {elem} bytes from byte {offset} do not fit in bufferView {} ({} bytes)",
                view.index(),
                bytes.len()
            ),
        )),
    }
}

/// Elements an accessor may hold: 2^28 (a 268M-vertex level is no level; a count of 2^62 used
/// to abort on the allocation).
pub(super) const MAX_ELEMENTS: usize = 1 << 28;

fn checked_count(ctx: &Ctx, part: &Part, count: usize) -> Result<usize, ImportError> {
    if count > MAX_ELEMENTS {
        return Err(ctx.err(
            part.clone(),
            format!(
                "count {count} is more than the {MAX_ELEMENTS} elements an accessor may hold here"
            ),
        ));
    }
    Ok(count)
}

/// The accessor's values as f32, flat, with its component count (one of `allowed`).
pub(super) fn read_f32(
    ctx: &Ctx,
    accessor: &gltf::Accessor,
    allowed: &[usize],
) -> Result<(Vec<f32>, usize), ImportError> {
    let part = Part::Accessor(accessor.index());
    let n = match accessor.dimensions() {
        Dimensions::Scalar => 1,
        Dimensions::Vec2 => 2,
        Dimensions::Vec3 => 3,
        Dimensions::Vec4 => 4,
        d => return Err(ctx.err(part, format!("type {d:?} is not a vertex attribute type"))),
    };
    if !allowed.contains(&n) {
        return Err(ctx.err(
            part,
            format!("has {n} components, expected one of {allowed:?}"),
        ));
    }
    let t = accessor.data_type();
    let csize = component_size(t);
    let count = checked_count(ctx, &part, accessor.count())?;
    let normalized = accessor.normalized();
    // The view is checked before anything is allocated for it.
    let viewed = match accessor.view() {
        Some(view) => Some(checked_view(
            ctx,
            &part,
            &view,
            accessor.offset(),
            count,
            n * csize,
        )?),
        None => None,
    };
    let mut out = vec![0.0f32; count * n];
    if let Some((bytes, stride)) = viewed {
        for (i, dst) in out.chunks_exact_mut(n).enumerate() {
            let at = accessor.offset() + i * stride;
            for (c, d) in dst.iter_mut().enumerate() {
                *d = component(&bytes[at + c * csize..], t, normalized);
            }
        }
    }
    if let Some(sparse) = accessor.sparse() {
        let idx = sparse.indices();
        let it = match idx.index_type() {
            gltf::accessor::sparse::IndexType::U8 => DataType::U8,
            gltf::accessor::sparse::IndexType::U16 => DataType::U16,
            gltf::accessor::sparse::IndexType::U32 => DataType::U32,
        };
        let k = sparse.count();
        let isz = component_size(it);
        let (ib, _) = checked_view(ctx, &part, &idx.view(), idx.offset(), k, isz)?;
        let vals = sparse.values();
        let (vb, _) = checked_view(ctx, &part, &vals.view(), vals.offset(), k, n * csize)?;
        for s in 0..k {
            let i = unsigned(&ib[idx.offset() + s * isz..], it) as usize;
            if i >= count {
                return Err(ctx.err(
                    part,
                    format!("sparse index {i} is out of range (count {count})"),
                ));
            }
            for c in 0..n {
                let at = vals.offset() + (s * n + c) * csize;
                out[i * n + c] = component(&vb[at..], t, normalized);
            }
        }
    }
    if let Some(bad) = out.iter().position(|v| !v.is_finite()) {
        return Err(ctx.err(
            part,
            format!("element {} is not finite ({})", bad / n, out[bad]),
        ));
    }
    Ok((out, n))
}

/// An index accessor (unsigned scalars) as u32.
pub(super) fn read_indices(ctx: &Ctx, accessor: &gltf::Accessor) -> Result<Vec<u32>, ImportError> {
    let part = Part::Accessor(accessor.index());
    if accessor.dimensions() != Dimensions::Scalar || accessor.sparse().is_some() {
        return Err(ctx.err(part, "indices must be a dense SCALAR accessor".to_string()));
    }
    let t = accessor.data_type();
    if !matches!(t, DataType::U8 | DataType::U16 | DataType::U32) {
        return Err(ctx.err(
            part,
            format!("indices must be unsigned integers, got {t:?}"),
        ));
    }
    let count = checked_count(ctx, &part, accessor.count())?;
    let Some(view) = accessor.view() else {
        return Ok(vec![0; count]);
    };
    let csize = component_size(t);
    let (bytes, stride) = checked_view(ctx, &part, &view, accessor.offset(), count, csize)?;
    Ok((0..count)
        .map(|i| unsigned(&bytes[accessor.offset() + i * stride..], t))
        .collect())
}
