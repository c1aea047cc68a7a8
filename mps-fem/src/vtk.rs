//! VTK XML output for ParaView: one `.vtu` per frame (points with
//! `VTK_VERTEX` cells, inline base64 binary arrays) and a `.pvd` collection
//! holding each frame's time. Hand-written: the format is small, and this
//! keeps the output byte-stable and free of C build dependencies.

use crate::frame::{self, Frame, StructureFrame};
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

/// A data array's values.
pub enum Values {
    F64(Vec<f64>),
    U8(Vec<u8>),
    U32(Vec<u32>),
    I64(Vec<i64>),
}

/// A named point array with its number of components.
pub struct Field {
    pub name: &'static str,
    pub components: usize,
    pub values: Values,
}

/// One data array, base64 binary (a UInt64 byte count, then the data) or
/// ASCII.
fn data_array(out: &mut String, name: &str, components: usize, v: &Values, ascii: bool) {
    let (vtk_type, bytes, text): (&str, Vec<u8>, Option<String>) = match v {
        Values::F64(x) => (
            "Float64",
            x.iter().flat_map(|y| y.to_le_bytes()).collect(),
            ascii.then(|| ascii_of(x.iter())),
        ),
        Values::U8(x) => ("UInt8", x.clone(), ascii.then(|| ascii_of(x.iter()))),
        Values::U32(x) => (
            "UInt32",
            x.iter().flat_map(|y| y.to_le_bytes()).collect(),
            ascii.then(|| ascii_of(x.iter())),
        ),
        Values::I64(x) => (
            "Int64",
            x.iter().flat_map(|y| y.to_le_bytes()).collect(),
            ascii.then(|| ascii_of(x.iter())),
        ),
    };
    let _ = write!(out, "        <DataArray type=\"{vtk_type}\" Name=\"{name}\" NumberOfComponents=\"{components}\" ");
    match text {
        Some(text) => {
            let _ = writeln!(out, "format=\"ascii\">\n{text}\n        </DataArray>");
        }
        None => {
            let mut buf = (bytes.len() as u64).to_le_bytes().to_vec();
            buf.extend_from_slice(&bytes);
            let _ = writeln!(
                out,
                "format=\"binary\">\n{}\n        </DataArray>",
                base64(&buf)
            );
        }
    }
}

fn ascii_of<T: std::fmt::Display>(v: impl Iterator<Item = T>) -> String {
    v.map(|x| x.to_string()).collect::<Vec<_>>().join(" ")
}

/// The `.vtu` text of an unstructured grid: points (3 components each),
/// point arrays, and cells given by connectivity, offsets and VTK types.
pub fn grid(
    points: Vec<f64>,
    point_data: &[Field],
    connectivity: Vec<i64>,
    offsets: Vec<i64>,
    types: Vec<u8>,
    ascii: bool,
) -> String {
    let n = points.len() / 3;
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n");
    let _ = writeln!(
        s,
        "  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{}\">",
        types.len()
    );
    let scalars = point_data
        .iter()
        .find(|f| f.components == 1)
        .map(|f| f.name);
    let vectors = point_data
        .iter()
        .find(|f| f.components == 3)
        .map(|f| f.name);
    s.push_str("      <PointData");
    if let Some(x) = scalars {
        let _ = write!(s, " Scalars=\"{x}\"");
    }
    if let Some(x) = vectors {
        let _ = write!(s, " Vectors=\"{x}\"");
    }
    s.push_str(">\n");
    for f in point_data {
        data_array(&mut s, f.name, f.components, &f.values, ascii);
    }
    s.push_str("      </PointData>\n      <Points>\n");
    data_array(&mut s, "Points", 3, &Values::F64(points), ascii);
    s.push_str("      </Points>\n      <Cells>\n");
    data_array(&mut s, "connectivity", 1, &Values::I64(connectivity), ascii);
    data_array(&mut s, "offsets", 1, &Values::I64(offsets), ascii);
    data_array(&mut s, "types", 1, &Values::U8(types), ascii);
    s.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n</VTKFile>\n");
    s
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
    let n = idx.len() as i64;
    let fields = [
        Field {
            name: "pressure",
            components: 1,
            values: Values::F64(idx.iter().map(|&i| f.pressure[i]).collect()),
        },
        Field {
            name: "velocity",
            components: 3,
            values: Values::F64(idx.iter().flat_map(|&i| f.vel[i]).collect()),
        },
        Field {
            name: "kind",
            components: 1,
            values: Values::U8(idx.iter().map(|&i| f.kind[i]).collect()),
        },
        Field {
            name: "free_surface",
            components: 1,
            values: Values::U8(idx.iter().map(|&i| f.free_surface[i]).collect()),
        },
        Field {
            name: "id",
            components: 1,
            values: Values::U32(idx.iter().map(|&i| f.id[i]).collect()),
        },
    ];
    grid(
        idx.iter().flat_map(|&i| f.pos[i]).collect(),
        &fields,
        (0..n).collect(),
        (1..=n).collect(),
        vec![1u8; n as usize], // VTK_VERTEX
        ascii,
    )
}

/// The `.vtu` text of a structure frame: every body's nodes (deformed,
/// global) with point arrays `displacement` (elastic, body frame),
/// `rotation` (beams), `von_mises` (solids, Pa; 0 elsewhere) and `body`
/// (index); cells are VTK_HEXAHEDRON, VTK_LINE (beams) or VTK_VERTEX
/// (rigid bodies, at the cg).
pub fn structure_grid(f: &StructureFrame, ascii: bool) -> String {
    let mut pts = Vec::new();
    let (mut disp, mut rot, mut vm, mut body) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut conn, mut offs, mut types) = (Vec::new(), Vec::new(), Vec::new());
    for (k, b) in f.bodies.iter().enumerate() {
        let base = (pts.len() / 3) as i64;
        let n = b.points.len();
        pts.extend(b.points.iter().flatten());
        disp.extend(b.displacement.iter().flatten());
        for i in 0..n {
            rot.extend(b.rotation.get(i).copied().unwrap_or([0.0; 3]));
            vm.push(b.von_mises.get(i).copied().unwrap_or(0.0));
            body.push(k as u32);
        }
        if b.cells.is_empty() {
            for i in 0..n as i64 {
                conn.push(base + i);
                offs.push(conn.len() as i64);
                types.push(1u8);
            }
        }
        for c in &b.cells {
            conn.extend(c.iter().map(|&i| base + i as i64));
            offs.push(conn.len() as i64);
            types.push(if c.len() == 8 { 12u8 } else { 3u8 });
        }
    }
    let fields = [
        Field {
            name: "von_mises",
            components: 1,
            values: Values::F64(vm),
        },
        Field {
            name: "displacement",
            components: 3,
            values: Values::F64(disp),
        },
        Field {
            name: "rotation",
            components: 3,
            values: Values::F64(rot),
        },
        Field {
            name: "body",
            components: 1,
            values: Values::U32(body),
        },
    ];
    grid(pts, &fields, conn, offs, types, ascii)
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
    /// Frames written (fluid and structure frames count apart).
    pub frames: usize,
    pub skipped: Vec<(PathBuf, String)>,
    /// The collections written: `fluid.pvd`, `structure.pvd`.
    pub pvds: Vec<PathBuf>,
}

/// Writes `RUN/vtk/fluid_NNNNNN.vtu` for every whole particle frame of a
/// run (every `every`-th) and `RUN/fluid.pvd`, and likewise
/// `structure_NNNNNN.vtu` and `RUN/structure.pvd` for the structures.
/// Frames that cannot be read (a run that is still writing, or was killed)
/// are skipped and reported.
pub fn export(
    run_dir: &Path,
    every: usize,
    sel: Selection,
    ascii: bool,
) -> std::io::Result<ExportReport> {
    let out_dir = run_dir.join("vtk");
    std::fs::create_dir_all(&out_dir)?;
    let mut rep = ExportReport::default();
    let fluid = frame::list(run_dir)?;
    let structures = frame::list_structures(run_dir)?;
    let mut sets: Vec<(&str, Vec<(u64, PathBuf)>)> = vec![("structure", structures)];
    if !fluid.is_empty() || sets[0].1.is_empty() {
        sets.insert(0, ("fluid", fluid));
    }
    for (what, files) in sets {
        if what == "structure" && files.is_empty() {
            continue;
        }
        let mut entries = Vec::new();
        for (n, (k, path)) in files.iter().enumerate() {
            if n % every.max(1) != 0 {
                continue;
            }
            let made = if what == "fluid" {
                frame::read(path).map(|f| (f.time, unstructured_grid(&f, sel, ascii)))
            } else {
                frame::read_structures(path).map(|f| (f.time, structure_grid(&f, ascii)))
            };
            match made {
                Ok((time, text)) => {
                    let name = format!("{what}_{k:06}.vtu");
                    frame::write_atomic(&out_dir.join(&name), text.as_bytes())?;
                    entries.push((time, format!("vtk/{name}")));
                    rep.frames += 1;
                }
                Err(e) => rep.skipped.push((path.clone(), e.to_string())),
            }
        }
        let pvd = run_dir.join(format!("{what}.pvd"));
        frame::write_atomic(&pvd, collection(&entries).as_bytes())?;
        rep.pvds.push(pvd);
    }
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
