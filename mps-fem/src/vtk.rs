//! VTK XML output for ParaView: one `.vtu` per frame (points with
//! `VTK_VERTEX` cells, inline base64 binary arrays) and a `.pvd` collection
//! holding each frame's time. Hand-written: the format is small, and this
//! keeps the output byte-stable and free of C build dependencies.

use crate::frame::{self, Frame};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 with padding.
pub fn base64(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                out.push(B64[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// One data array in VTK's binary encoding: a UInt64 byte count, then the data.
fn data_array(
    out: &mut String,
    name: &str,
    vtk_type: &str,
    components: usize,
    bytes: &[u8],
    ascii: Option<String>,
) {
    let _ = write!(out, "        <DataArray type=\"{vtk_type}\" Name=\"{name}\" NumberOfComponents=\"{components}\" ");
    match ascii {
        Some(text) => {
            let _ = writeln!(out, "format=\"ascii\">\n{text}\n        </DataArray>");
        }
        None => {
            let mut buf = (bytes.len() as u64).to_le_bytes().to_vec();
            buf.extend_from_slice(bytes);
            let _ = writeln!(
                out,
                "format=\"binary\">\n{}\n        </DataArray>",
                base64(&buf)
            );
        }
    }
}

fn f64_bytes(v: impl Iterator<Item = f64>) -> Vec<u8> {
    v.flat_map(|x| x.to_le_bytes()).collect()
}

fn ascii_of<T: std::fmt::Display>(v: impl Iterator<Item = T>) -> String {
    v.map(|x| x.to_string()).collect::<Vec<_>>().join(" ")
}

/// Which particles a `.vtu` holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Selection {
    All,
    Fluid,
}

/// The `.vtu` text of a frame's particles: point arrays `pressure` (Pa),
/// `velocity` (m/s), `kind` (0 fluid, 1 wall, 2 dummy), `free_surface`
/// (0/1) and `id`.
pub fn unstructured_grid(f: &Frame, sel: Selection, ascii: bool) -> String {
    let idx: Vec<usize> = (0..f.id.len())
        .filter(|&i| sel == Selection::All || f.kind[i] == 0)
        .collect();
    let n = idx.len();
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n");
    let _ = writeln!(
        s,
        "  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{n}\">"
    );
    s.push_str("      <PointData Scalars=\"pressure\" Vectors=\"velocity\">\n");
    let pick = |a: Option<String>| if ascii { a } else { None };
    data_array(
        &mut s,
        "pressure",
        "Float64",
        1,
        &f64_bytes(idx.iter().map(|&i| f.pressure[i])),
        pick(Some(ascii_of(idx.iter().map(|&i| f.pressure[i])))),
    );
    data_array(
        &mut s,
        "velocity",
        "Float64",
        3,
        &f64_bytes(idx.iter().flat_map(|&i| f.vel[i])),
        pick(Some(ascii_of(idx.iter().flat_map(|&i| f.vel[i])))),
    );
    let kind: Vec<u8> = idx.iter().map(|&i| f.kind[i]).collect();
    data_array(
        &mut s,
        "kind",
        "UInt8",
        1,
        &kind,
        pick(Some(ascii_of(kind.iter()))),
    );
    let fs: Vec<u8> = idx.iter().map(|&i| f.free_surface[i]).collect();
    data_array(
        &mut s,
        "free_surface",
        "UInt8",
        1,
        &fs,
        pick(Some(ascii_of(fs.iter()))),
    );
    let ids: Vec<u8> = idx.iter().flat_map(|&i| f.id[i].to_le_bytes()).collect();
    data_array(
        &mut s,
        "id",
        "UInt32",
        1,
        &ids,
        pick(Some(ascii_of(idx.iter().map(|&i| f.id[i])))),
    );
    s.push_str("      </PointData>\n      <Points>\n");
    data_array(
        &mut s,
        "Points",
        "Float64",
        3,
        &f64_bytes(idx.iter().flat_map(|&i| f.pos[i])),
        pick(Some(ascii_of(idx.iter().flat_map(|&i| f.pos[i])))),
    );
    s.push_str("      </Points>\n      <Cells>\n");
    let conn: Vec<u8> = (0..n as i64).flat_map(|k| k.to_le_bytes()).collect();
    data_array(
        &mut s,
        "connectivity",
        "Int64",
        1,
        &conn,
        pick(Some(ascii_of(0..n as i64))),
    );
    let offs: Vec<u8> = (1..=n as i64).flat_map(|k| k.to_le_bytes()).collect();
    data_array(
        &mut s,
        "offsets",
        "Int64",
        1,
        &offs,
        pick(Some(ascii_of(1..=n as i64))),
    );
    let types = vec![1u8; n]; // VTK_VERTEX
    data_array(
        &mut s,
        "types",
        "UInt8",
        1,
        &types,
        pick(Some(ascii_of(types.iter()))),
    );
    s.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    s
}

/// A `.pvd` collection of (time, relative file) pairs.
pub fn collection(entries: &[(f64, String)]) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"1.0\" byte_order=\"LittleEndian\">\n  <Collection>\n",
    );
    for (t, file) in entries {
        let _ = writeln!(
            s,
            "    <DataSet timestep=\"{t:.9e}\" part=\"0\" file=\"{file}\"/>"
        );
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    s
}

/// What `export` did.
#[derive(Debug, Default)]
pub struct ExportReport {
    pub frames: usize,
    pub skipped: Vec<(PathBuf, String)>,
    pub pvd: PathBuf,
}

/// Writes `RUN/vtk/fluid_NNNNNN.vtu` for every whole frame of a run (every
/// `every`-th) and `RUN/fluid.pvd`. Frames that cannot be read (a run that
/// is still writing, or was killed) are skipped and reported.
pub fn export(
    run_dir: &Path,
    every: usize,
    sel: Selection,
    ascii: bool,
) -> std::io::Result<ExportReport> {
    let frames = frame::list(run_dir)?;
    let out_dir = run_dir.join("vtk");
    std::fs::create_dir_all(&out_dir)?;
    let mut entries = Vec::new();
    let mut rep = ExportReport::default();
    for (n, (k, path)) in frames.iter().enumerate() {
        if n % every.max(1) != 0 {
            continue;
        }
        match frame::read(path) {
            Ok(f) => {
                let name = format!("fluid_{k:06}.vtu");
                frame::write_atomic(
                    &out_dir.join(&name),
                    unstructured_grid(&f, sel, ascii).as_bytes(),
                )?;
                entries.push((f.time, format!("vtk/{name}")));
                rep.frames += 1;
            }
            Err(e) => rep.skipped.push((path.clone(), e.to_string())),
        }
    }
    rep.pvd = run_dir.join("fluid.pvd");
    frame::write_atomic(&rep.pvd, collection(&entries).as_bytes())?;
    Ok(rep)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_known_vectors() {
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foo"), "Zm9v");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }
}
