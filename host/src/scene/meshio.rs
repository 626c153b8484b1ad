//! Vertex lists from OBJ and STL (ASCII or binary) files, for convex
//! particle shapes (only the vertices matter, since the shape is their
//! convex hull), and triangle lists for mesh walls.

use std::path::Path;

/// A path's extension in lower case, which names its format.
fn extension(path: &Path) -> String {
    path.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// The vertices of an OBJ or STL file; the error names the line or byte.
pub fn read_points(path: &Path) -> Result<Vec<[f64; 3]>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read the file: {e}"))?;
    points_from_bytes(&bytes, &extension(path))
}

/// [`read_points`] of a file's bytes, in the format `ext` ("obj" or
/// "stl") names.
pub fn points_from_bytes(bytes: &[u8], ext: &str) -> Result<Vec<[f64; 3]>, String> {
    let pts = match ext {
        "obj" => read_obj(bytes)?,
        "stl" => read_stl(bytes)?,
        _ => return Err("unknown mesh format: the file must end in .obj or .stl".into()),
    };
    let mut out: Vec<[f64; 3]> = Vec::new();
    for p in pts {
        if !p.iter().all(|c| c.is_finite()) {
            return Err(format!("a vertex is not finite: {p:?}"));
        }
        if !out.contains(&p) {
            out.push(p);
        }
    }
    Ok(out)
}

/// The triangles of an OBJ (faces fan-triangulated) or STL file.
pub fn read_triangles(path: &Path) -> Result<Vec<[[f64; 3]; 3]>, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read the file: {e}"))?;
    triangles_from_bytes(&bytes, &extension(path))
}

/// [`read_triangles`] of a file's bytes, in the format `ext` names.
pub fn triangles_from_bytes(bytes: &[u8], ext: &str) -> Result<Vec<[[f64; 3]; 3]>, String> {
    let tris = match ext {
        "stl" => {
            let pts = read_stl(bytes)?;
            if pts.len() % 3 != 0 {
                return Err(format!("{} vertices: not whole facets of three", pts.len()));
            }
            pts.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
        }
        "obj" => read_obj_faces(bytes)?,
        _ => return Err("unknown mesh format: the file must end in .obj or .stl".into()),
    };
    for (k, t) in tris.iter().enumerate() {
        if !t.iter().flatten().all(|c| c.is_finite()) {
            return Err(format!(
                "triangle {k} has a vertex that is not finite: {t:?}"
            ));
        }
    }
    if tris.is_empty() {
        return Err("the file holds no triangles".into());
    }
    Ok(tris)
}

fn read_obj_faces(bytes: &[u8]) -> Result<Vec<[[f64; 3]; 3]>, String> {
    let text =
        std::str::from_utf8(bytes).map_err(|_| "the OBJ file is not UTF-8 text".to_string())?;
    let mut pts = Vec::new();
    let mut tris = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => pts.push(parse3(it, k + 1)?),
            Some("f") => {
                let mut idx = Vec::new();
                for tok in it {
                    let first = tok.split('/').next().unwrap_or("");
                    let i: i64 = first.parse().map_err(|_| {
                        format!("line {}: face index `{tok}` is not a number", k + 1)
                    })?;
                    // OBJ indices count from 1; negative ones from the end.
                    let j = if i > 0 { i - 1 } else { pts.len() as i64 + i };
                    let p = usize::try_from(j)
                        .ok()
                        .and_then(|j| pts.get(j))
                        .ok_or_else(|| {
                            format!(
                                "line {}: face index {i} names no vertex (there are {})",
                                k + 1,
                                pts.len()
                            )
                        })?;
                    idx.push(*p);
                }
                if idx.len() < 3 {
                    return Err(format!("line {}: a face needs three vertices", k + 1));
                }
                for w in 1..idx.len() - 1 {
                    tris.push([idx[0], idx[w], idx[w + 1]]);
                }
            }
            _ => {}
        }
    }
    Ok(tris)
}

fn parse3<'a>(mut it: impl Iterator<Item = &'a str>, line: usize) -> Result<[f64; 3], String> {
    let mut p = [0.0; 3];
    for c in p.iter_mut() {
        let tok = it
            .next()
            .ok_or_else(|| format!("line {line}: a vertex needs three coordinates"))?;
        *c = tok
            .parse()
            .map_err(|_| format!("line {line}: `{tok}` is not a number"))?;
    }
    Ok(p)
}

fn read_obj(bytes: &[u8]) -> Result<Vec<[f64; 3]>, String> {
    let text =
        std::str::from_utf8(bytes).map_err(|_| "the OBJ file is not UTF-8 text".to_string())?;
    let mut pts = Vec::new();
    for (k, line) in text.lines().enumerate() {
        let mut it = line.split_whitespace();
        if it.next() == Some("v") {
            pts.push(parse3(it, k + 1)?);
        }
    }
    Ok(pts)
}

fn read_stl(bytes: &[u8]) -> Result<Vec<[f64; 3]>, String> {
    let is_ascii = bytes.starts_with(b"solid")
        && std::str::from_utf8(bytes).is_ok_and(|t| t.contains("facet"));
    if is_ascii {
        let text = std::str::from_utf8(bytes).map_err(|_| "bad STL text".to_string())?;
        let mut pts = Vec::new();
        for (k, line) in text.lines().enumerate() {
            let mut it = line.split_whitespace();
            if it.next() == Some("vertex") {
                pts.push(parse3(it, k + 1)?);
            }
        }
        return Ok(pts);
    }
    if bytes.len() < 84 {
        return Err(format!(
            "binary STL of {} bytes: shorter than its 84-byte header",
            bytes.len()
        ));
    }
    let n = u32::from_le_bytes([bytes[80], bytes[81], bytes[82], bytes[83]]) as usize;
    let need = 84 + 50 * n;
    if bytes.len() < need {
        return Err(format!(
            "binary STL says {n} triangles ({need} bytes) but has {} bytes",
            bytes.len()
        ));
    }
    let mut pts = Vec::with_capacity(3 * n);
    for t in 0..n {
        let base = 84 + 50 * t + 12;
        for v in 0..3 {
            let mut p = [0.0; 3];
            for (c, out) in p.iter_mut().enumerate() {
                let o = base + 12 * v + 4 * c;
                *out =
                    f32::from_le_bytes([bytes[o], bytes[o + 1], bytes[o + 2], bytes[o + 3]]) as f64;
            }
            pts.push(p);
        }
    }
    Ok(pts)
}
