//! VTK XML output for ParaView (`post vtk`): three series of `.vtu` files,
//! each with a `.pvd` collection holding the frames' times, so ParaView
//! shows them as separate blocks: `fluid` (fluid particles and the tank's
//! wall and dummy particles), `boundary` (the boundary particles of
//! bodies) and `structure` (hexahedra, beam lines, rigid bodies' cgs).
//! Particles are `VTK_VERTEX` cells; arrays are raw appended binary (the
//! default: written from the frame's arrays through one buffer), inline
//! base64 or ASCII ([`Encoding`]); [`read_vtu_arrays`] reads them back.
//! Hand-written: the format is small, and this keeps the output
//! byte-stable and free of C build dependencies.

use crate::frame::{self, BoundaryMap, Frame, StructureFrame};
use nalgebra::{Rotation3, Vector3};
use rayon::prelude::*;
use std::borrow::Cow;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 with padding.
pub fn base64(bytes: &[u8]) -> String {
    let mut out = String::with_capacity(bytes.len().div_ceil(3) * 4);
    base64_into(&mut out, bytes);
    out
}

/// Appends the base64 of `bytes` to `out`, a block at a time.
fn base64_into(out: &mut String, bytes: &[u8]) {
    out.reserve(bytes.len().div_ceil(3) * 4);
    let mut block = [0u8; 4096];
    for chunk in bytes.chunks(3 * 1024) {
        let mut k = 0;
        let whole = chunk.chunks_exact(3);
        let rest = whole.remainder();
        for c in whole {
            let n = (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32;
            block[k] = B64[(n >> 18) as usize];
            block[k + 1] = B64[(n >> 12 & 63) as usize];
            block[k + 2] = B64[(n >> 6 & 63) as usize];
            block[k + 3] = B64[(n & 63) as usize];
            k += 4;
        }
        if !rest.is_empty() {
            let n = (rest[0] as u32) << 16 | (*rest.get(1).unwrap_or(&0) as u32) << 8;
            block[k] = B64[(n >> 18) as usize];
            block[k + 1] = B64[(n >> 12 & 63) as usize];
            block[k + 2] = if rest.len() == 2 {
                B64[(n >> 6 & 63) as usize]
            } else {
                b'='
            };
            block[k + 3] = b'=';
            k += 4;
        }
        out.push_str(std::str::from_utf8(&block[..k]).expect("base64 is ASCII"));
    }
}

/// How a `.vtu` stores its data arrays.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Encoding {
    /// `<AppendedData encoding="raw">` after the XML: each array's
    /// little-endian bytes after a UInt64 byte count, at its `offset`
    /// from the `_` marker (the fastest to write and to read).
    #[default]
    Raw,
    /// Inline base64 (`format="binary"`, a UInt64 byte count then the
    /// data, one block): plain text, as mps-gen's particle sets.
    Base64,
    /// Inline text (`format="ascii"`; numbers in Rust's shortest
    /// round-trip form), for debugging.
    Ascii,
}

impl Encoding {
    /// The names [`Encoding::parse`] takes.
    pub const NAMES: [&'static str; 3] = ["raw", "base64", "ascii"];

    pub fn parse(name: &str) -> Result<Encoding, String> {
        match name {
            "raw" => Ok(Encoding::Raw),
            "base64" => Ok(Encoding::Base64),
            "ascii" => Ok(Encoding::Ascii),
            _ => Err(format!(
                "--encoding {name}: unknown encoding; give one of {}",
                Encoding::NAMES.join(", ")
            )),
        }
    }
}

/// The scalar types of the arrays written (VTK name, little-endian bytes).
trait Scalar: Copy + std::fmt::Display {
    const VTK: &'static str;
    const SIZE: usize;
    fn put_le(self, out: &mut [u8]);
    fn from_le(b: &[u8]) -> Self;
}

macro_rules! scalar {
    ($t:ty, $name:literal) => {
        impl Scalar for $t {
            const VTK: &'static str = $name;
            const SIZE: usize = std::mem::size_of::<$t>();
            fn put_le(self, out: &mut [u8]) {
                out.copy_from_slice(&self.to_le_bytes());
            }
            fn from_le(b: &[u8]) -> Self {
                <$t>::from_le_bytes(b.try_into().expect("a whole value"))
            }
        }
    };
}
scalar!(f64, "Float64");
scalar!(u8, "UInt8");
scalar!(u32, "UInt32");
scalar!(i64, "Int64");

/// A data array's values, borrowed from where they live or owned.
#[derive(Clone, Debug, PartialEq)]
pub enum Values<'a> {
    F64(Cow<'a, [f64]>),
    U8(Cow<'a, [u8]>),
    U32(Cow<'a, [u32]>),
    I64(Cow<'a, [i64]>),
    /// `start, start + 1, ..., start + n - 1` (Int64), never stored: the
    /// connectivity and offsets of vertex cells.
    Count {
        start: i64,
        n: usize,
    },
}

impl Values<'_> {
    fn vtk_type(&self) -> &'static str {
        match self {
            Values::F64(_) => f64::VTK,
            Values::U8(_) => u8::VTK,
            Values::U32(_) => u32::VTK,
            Values::I64(_) | Values::Count { .. } => i64::VTK,
        }
    }

    fn size(&self) -> usize {
        match self {
            Values::F64(_) => 8,
            Values::U8(_) => 1,
            Values::U32(_) => 4,
            Values::I64(_) | Values::Count { .. } => 8,
        }
    }

    /// The number of values.
    pub fn len(&self) -> usize {
        match self {
            Values::F64(v) => v.len(),
            Values::U8(v) => v.len(),
            Values::U32(v) => v.len(),
            Values::I64(v) => v.len(),
            Values::Count { n, .. } => *n,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values as f64 (exact for integers below 2^53).
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            Values::F64(v) => v.to_vec(),
            Values::U8(v) => v.iter().map(|&x| x as f64).collect(),
            Values::U32(v) => v.iter().map(|&x| x as f64).collect(),
            Values::I64(v) => v.iter().map(|&x| x as f64).collect(),
            Values::Count { start, n } => (0..*n).map(|i| (start + i as i64) as f64).collect(),
        }
    }
}

/// A named data array with its number of components; `pick`: only these
/// tuples of `values`, in this order (gathered while writing).
pub struct Field<'a> {
    pub name: &'static str,
    pub components: usize,
    pub values: Values<'a>,
    pub pick: Option<&'a [usize]>,
}

impl<'a> Field<'a> {
    /// All of `values`.
    pub fn new(name: &'static str, components: usize, values: Values<'a>) -> Self {
        Field {
            name,
            components,
            values,
            pick: None,
        }
    }

    /// The tuples `pick` of `values`.
    pub fn picked(
        name: &'static str,
        components: usize,
        values: Values<'a>,
        pick: &'a [usize],
    ) -> Self {
        Field {
            name,
            components,
            values,
            pick: Some(pick),
        }
    }

    /// Values written.
    fn len(&self) -> usize {
        match self.pick {
            Some(p) => p.len() * self.components,
            None => self.values.len(),
        }
    }
}

/// An unstructured grid: points (3 components), point arrays, and cells by
/// connectivity, offsets (Int64) and VTK cell types (UInt8).
pub struct Grid<'a> {
    pub points: Field<'a>,
    pub point_data: Vec<Field<'a>>,
    pub connectivity: Field<'a>,
    pub offsets: Field<'a>,
    pub types: Field<'a>,
}

impl<'a> Grid<'a> {
    /// A grid of `VTK_VERTEX` cells, one per point (connectivity and
    /// offsets counted, not stored).
    pub fn vertices(points: Field<'a>, point_data: Vec<Field<'a>>, types: &'a [u8]) -> Self {
        let n = points.len() / 3;
        Grid {
            points,
            point_data,
            connectivity: Field::new("connectivity", 1, Values::Count { start: 0, n }),
            offsets: Field::new("offsets", 1, Values::Count { start: 1, n }),
            types: Field::new("types", 1, Values::U8(Cow::Borrowed(&types[..n]))),
        }
    }
}

/// Values in pieces of at most this many (gathered, counted or converted
/// to bytes a piece at a time).
const PIECE: usize = 8192;

/// Where array values go, a piece at a time.
trait Sink {
    fn put<T: Scalar>(&mut self, v: &[T]) -> std::io::Result<()>;
}

/// Feeds the values of `f` to `sink` in order, gathering picked tuples.
fn feed(f: &Field, sink: &mut impl Sink) -> std::io::Result<()> {
    fn typed<T: Scalar>(
        v: &[T],
        c: usize,
        pick: Option<&[usize]>,
        sink: &mut impl Sink,
    ) -> std::io::Result<()> {
        let Some(pick) = pick else {
            return sink.put(v);
        };
        let per = (PIECE / c).max(1);
        let mut buf = Vec::with_capacity(per * c);
        for part in pick.chunks(per) {
            buf.clear();
            for &i in part {
                buf.extend_from_slice(&v[i * c..(i + 1) * c]);
            }
            sink.put(&buf)?;
        }
        Ok(())
    }
    let (c, p) = (f.components, f.pick);
    match &f.values {
        Values::F64(v) => typed(v, c, p, sink),
        Values::U8(v) => typed(v, c, p, sink),
        Values::U32(v) => typed(v, c, p, sink),
        Values::I64(v) => typed(v, c, p, sink),
        Values::Count { start, n } => {
            let mut buf = Vec::with_capacity(PIECE.min(*n));
            for a in (0..*n).step_by(PIECE) {
                buf.clear();
                buf.extend((a..(a + PIECE).min(*n)).map(|i| start + i as i64));
                sink.put(&buf)?;
            }
            Ok(())
        }
    }
}

/// Little-endian bytes into a growing buffer (base64 input).
struct Bytes(Vec<u8>);

impl Sink for Bytes {
    fn put<T: Scalar>(&mut self, v: &[T]) -> std::io::Result<()> {
        let at = self.0.len();
        self.0.resize(at + v.len() * T::SIZE, 0);
        for (o, &x) in self.0[at..].chunks_exact_mut(T::SIZE).zip(v) {
            x.put_le(o);
        }
        Ok(())
    }
}

/// Space-separated text.
struct Text(String);

impl Sink for Text {
    fn put<T: Scalar>(&mut self, v: &[T]) -> std::io::Result<()> {
        for x in v {
            if !self.0.is_empty() {
                self.0.push(' ');
            }
            let _ = write!(self.0, "{x}");
        }
        Ok(())
    }
}

/// Bytes to a writer through one buffer of `OUT_BUFFER` bytes: values are
/// converted to little-endian bytes straight into it, and it is handed to
/// the writer whole (one large write per buffer).
struct Out<'w, W: std::io::Write> {
    w: &'w mut W,
    buf: Vec<u8>,
    bytes: u64,
}

/// The write size of the raw encoding, bytes.
const OUT_BUFFER: usize = 1 << 20;

impl<'w, W: std::io::Write> Out<'w, W> {
    fn new(w: &'w mut W) -> Self {
        Out {
            w,
            buf: Vec::with_capacity(OUT_BUFFER),
            bytes: 0,
        }
    }

    fn text(&mut self, s: &[u8]) -> std::io::Result<()> {
        self.bytes += s.len() as u64;
        if self.buf.len() + s.len() > OUT_BUFFER {
            self.flush()?;
        }
        if s.len() >= OUT_BUFFER {
            return self.w.write_all(s);
        }
        self.buf.extend_from_slice(s);
        Ok(())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.w.write_all(&self.buf)?;
        self.buf.clear();
        Ok(())
    }
}

impl<W: std::io::Write> Sink for Out<'_, W> {
    fn put<T: Scalar>(&mut self, mut v: &[T]) -> std::io::Result<()> {
        self.bytes += (v.len() * T::SIZE) as u64;
        while !v.is_empty() {
            let room = (OUT_BUFFER - self.buf.len()) / T::SIZE;
            if room == 0 {
                self.flush()?;
                continue;
            }
            let (now, rest) = v.split_at(room.min(v.len()));
            let at = self.buf.len();
            self.buf.resize(at + now.len() * T::SIZE, 0);
            for (o, &x) in self.buf[at..].chunks_exact_mut(T::SIZE).zip(now) {
                x.put_le(o);
            }
            v = rest;
        }
        Ok(())
    }
}

/// Writes the `.vtu` of `g` to `w`; returns the bytes written.
pub fn write_grid<W: std::io::Write>(w: &mut W, g: &Grid, enc: Encoding) -> std::io::Result<u64> {
    let n = g.points.len() / 3;
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n");
    let _ = writeln!(
        s,
        "  <UnstructuredGrid>\n    <Piece NumberOfPoints=\"{n}\" NumberOfCells=\"{}\">",
        g.types.len()
    );
    let scalars = g.point_data.iter().find(|f| f.components == 1);
    let vectors = g.point_data.iter().find(|f| f.components == 3);
    s.push_str("      <PointData");
    if let Some(f) = scalars {
        let _ = write!(s, " Scalars=\"{}\"", f.name);
    }
    if let Some(f) = vectors {
        let _ = write!(s, " Vectors=\"{}\"", f.name);
    }
    s.push_str(">\n");
    let mut offset = 0u64;
    let mut array = |s: &mut String, f: &Field| -> std::io::Result<()> {
        let _ = write!(
            s,
            "        <DataArray type=\"{}\" Name=\"{}\" NumberOfComponents=\"{}\" ",
            f.values.vtk_type(),
            f.name,
            f.components
        );
        match enc {
            Encoding::Raw => {
                let _ = writeln!(s, "format=\"appended\" offset=\"{offset}\"/>");
                offset += 8 + (f.len() * f.values.size()) as u64;
            }
            Encoding::Base64 => {
                let mut b = Bytes(Vec::with_capacity(8 + f.len() * f.values.size()));
                b.0.extend_from_slice(&((f.len() * f.values.size()) as u64).to_le_bytes());
                feed(f, &mut b)?;
                s.push_str("format=\"binary\">\n");
                base64_into(s, &b.0);
                s.push_str("\n        </DataArray>\n");
            }
            Encoding::Ascii => {
                let mut t = Text(String::new());
                feed(f, &mut t)?;
                let _ = writeln!(s, "format=\"ascii\">\n{}\n        </DataArray>", t.0);
            }
        }
        Ok(())
    };
    for f in &g.point_data {
        array(&mut s, f)?;
    }
    s.push_str("      </PointData>\n      <Points>\n");
    array(&mut s, &g.points)?;
    s.push_str("      </Points>\n      <Cells>\n");
    for f in [&g.connectivity, &g.offsets, &g.types] {
        array(&mut s, f)?;
    }
    s.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n");
    let mut out = Out::new(w);
    if enc == Encoding::Raw {
        s.push_str("  <AppendedData encoding=\"raw\">\n   _");
        out.text(s.as_bytes())?;
        let all = g
            .point_data
            .iter()
            .chain([&g.points, &g.connectivity, &g.offsets, &g.types]);
        for f in all {
            out.text(&((f.len() * f.values.size()) as u64).to_le_bytes())?;
            feed(f, &mut out)?;
        }
        out.text(b"\n  </AppendedData>\n</VTKFile>\n")?;
    } else {
        s.push_str("</VTKFile>\n");
        out.text(s.as_bytes())?;
    }
    out.flush()?;
    Ok(out.bytes)
}

/// The `.vtu` of `g` in memory.
pub fn grid_bytes(g: &Grid, enc: Encoding) -> Vec<u8> {
    let mut v = Vec::new();
    write_grid(&mut v, g, enc).expect("writing to memory");
    v
}

/// A data array read back from a `.vtu`.
#[derive(Clone, Debug, PartialEq)]
pub struct Array {
    pub name: String,
    pub components: usize,
    /// The element holding it: `PointData`, `Points`, `Cells`, ...
    pub section: String,
    pub values: Values<'static>,
}

/// What [`read_vtu_arrays`] reads: the piece's sizes and every data array.
#[derive(Clone, Debug, PartialEq)]
pub struct Vtu {
    pub points: usize,
    pub cells: usize,
    pub arrays: Vec<Array>,
}

impl Vtu {
    /// The array `name` of section `section`.
    pub fn get(&self, section: &str, name: &str) -> Option<&Array> {
        self.arrays
            .iter()
            .find(|a| a.section == section && a.name == name)
    }

    /// A point array's values as f64.
    pub fn point_f64(&self, name: &str) -> Option<Vec<f64>> {
        self.get("PointData", name).map(|a| a.values.to_f64())
    }

    /// The point arrays' names, in file order.
    pub fn point_names(&self) -> Vec<&str> {
        self.arrays
            .iter()
            .filter(|a| a.section == "PointData")
            .map(|a| a.name.as_str())
            .collect()
    }
}

/// The value of attribute `key` in the tag text `tag`.
fn attribute<'t>(tag: &'t str, key: &str) -> Option<&'t str> {
    let mut at = 0;
    while let Some(k) = tag[at..].find(key) {
        let s = at + k;
        at = s + key.len();
        let before = tag[..s].chars().last();
        if before.is_some_and(|c| c.is_ascii_whitespace()) && tag[at..].starts_with("=\"") {
            let v = at + 2;
            return tag[v..].find('"').map(|e| &tag[v..v + e]);
        }
    }
    None
}

fn typed_values(ty: &str, bytes: &[u8]) -> Result<Values<'static>, String> {
    fn of<T: Scalar>(b: &[u8]) -> Result<Vec<T>, String> {
        if !b.len().is_multiple_of(T::SIZE) {
            return Err(format!(
                "{} bytes is not a whole number of {} values",
                b.len(),
                T::VTK
            ));
        }
        Ok(b.chunks_exact(T::SIZE).map(T::from_le).collect())
    }
    Ok(match ty {
        "Float64" => Values::F64(of(bytes)?.into()),
        "UInt8" => Values::U8(of(bytes)?.into()),
        "UInt32" => Values::U32(of(bytes)?.into()),
        "Int64" => Values::I64(of(bytes)?.into()),
        _ => return Err(format!("type {ty} is not one post vtk writes")),
    })
}

fn ascii_values(ty: &str, text: &str) -> Result<Values<'static>, String> {
    fn of<T: std::str::FromStr>(text: &str) -> Result<Vec<T>, String> {
        text.split_ascii_whitespace()
            .map(|t| t.parse().map_err(|_| format!("`{t}` is not a number")))
            .collect()
    }
    Ok(match ty {
        "Float64" => Values::F64(of(text)?.into()),
        "UInt8" => Values::U8(of(text)?.into()),
        "UInt32" => Values::U32(of(text)?.into()),
        "Int64" => Values::I64(of(text)?.into()),
        _ => return Err(format!("type {ty} is not one post vtk writes")),
    })
}

/// Reads the data arrays of a `.vtu` as `post vtk` writes it, in any of
/// the three encodings (little-endian, UInt64 headers, uncompressed, one
/// piece); the message says what is wrong.
pub fn read_vtu_arrays(bytes: &[u8]) -> Result<Vtu, String> {
    let (head, data) = match bytes.windows(13).position(|w| w == b"<AppendedData") {
        Some(a) => {
            let u = bytes[a..]
                .iter()
                .position(|&b| b == b'_')
                .ok_or("<AppendedData> without its `_` marker")?;
            (&bytes[..a], Some(&bytes[a + u + 1..]))
        }
        None => (bytes, None),
    };
    let head = std::str::from_utf8(head).map_err(|e| format!("the XML is not UTF-8: {e}"))?;
    let root = head
        .find("<VTKFile")
        .map(|a| &head[a..a + head[a..].find('>').unwrap_or(0)])
        .ok_or("no <VTKFile>")?;
    if attribute(root, "header_type") != Some("UInt64") {
        return Err("header_type is not UInt64".into());
    }
    if attribute(root, "byte_order") != Some("LittleEndian") || root.contains("compressor") {
        return Err("not little-endian and uncompressed".into());
    }
    let (mut points, mut cells) = (None, None);
    let mut section = String::new();
    let mut arrays = Vec::new();
    let mut at = 0;
    while let Some(k) = head[at..].find('<') {
        let s = at + k;
        let e = s + head[s..].find('>').ok_or("a tag is not closed")?;
        let tag = &head[s + 1..e];
        at = e + 1;
        let name = tag.split_ascii_whitespace().next().unwrap_or("");
        match name {
            "Piece" => {
                let num = |k: &str| attribute(tag, k).and_then(|v| v.parse::<usize>().ok());
                points = num("NumberOfPoints");
                cells = num("NumberOfCells");
            }
            "PointData" | "CellData" | "Points" | "Cells" | "FieldData" => {
                section = name.to_string()
            }
            "DataArray" => {
                let name = attribute(tag, "Name").ok_or("a DataArray without a Name")?;
                let what = |m: String| format!("DataArray {name}: {m}");
                let ty = attribute(tag, "type").ok_or_else(|| what("no type".into()))?;
                let components = match attribute(tag, "NumberOfComponents") {
                    None => 1,
                    Some(c) => c
                        .parse()
                        .map_err(|_| what(format!("NumberOfComponents=\"{c}\"")))?,
                };
                let mut inline = || -> Result<&str, String> {
                    let end = head[at..]
                        .find("</DataArray>")
                        .ok_or_else(|| what("not closed".into()))?;
                    let text = &head[at..at + end];
                    at += end;
                    Ok(text)
                };
                let values = match attribute(tag, "format") {
                    Some("appended") => {
                        let data =
                            data.ok_or_else(|| what("appended, but no <AppendedData>".into()))?;
                        let off: usize = attribute(tag, "offset")
                            .and_then(|o| o.parse().ok())
                            .ok_or_else(|| what("no offset".into()))?;
                        let count = data
                            .get(off..off + 8)
                            .ok_or_else(|| what(format!("offset {off} is past the data")))?;
                        let count = u64::from_le_bytes(count.try_into().expect("8 bytes")) as usize;
                        let b = data.get(off + 8..off + 8 + count).ok_or_else(|| {
                            what(format!("{count} bytes claimed, fewer follow (truncated?)"))
                        })?;
                        typed_values(ty, b).map_err(what)?
                    }
                    Some("binary") => {
                        let b = crate::particle_set::decode_base64(&[inline()?]).map_err(what)?;
                        if b.len() < 8 {
                            return Err(what("shorter than its header".into()));
                        }
                        let count =
                            u64::from_le_bytes(b[..8].try_into().expect("8 bytes")) as usize;
                        let b = b.get(8..8 + count).ok_or_else(|| {
                            what(format!("{count} bytes claimed, fewer follow (truncated?)"))
                        })?;
                        typed_values(ty, b).map_err(what)?
                    }
                    Some("ascii") => ascii_values(ty, inline()?).map_err(what)?,
                    f => return Err(what(format!("format {f:?}"))),
                };
                arrays.push(Array {
                    name: name.to_string(),
                    components,
                    section: section.clone(),
                    values,
                });
            }
            _ => {}
        }
    }
    Ok(Vtu {
        points: points.ok_or("no <Piece NumberOfPoints=...>")?,
        cells: cells.ok_or("no <Piece NumberOfCells=...>")?,
        arrays,
    })
}

/// Which particles the fluid series holds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Selection {
    /// Fluid, and the tank's wall and dummy particles (told apart by `kind`).
    All,
    Fluid,
}

/// The point arrays of each series (the names `--fields` takes).
pub const FLUID_FIELDS: &[&str] = &["pressure", "velocity", "kind", "free_surface", "id"];
pub const BOUNDARY_FIELDS: &[&str] = &[
    "pressure", "velocity", "normal", "kind", "body", "group", "element", "id",
];
pub const STRUCTURE_FIELDS: &[&str] = &[
    "displacement",
    "rotation",
    "von_mises",
    "body",
    "area",
    "second_moment",
    "mass_per_length",
    "bending_moment",
    "shear_force",
];

/// Every point-array name of the three series, once each.
pub fn field_names() -> Vec<&'static str> {
    let mut out: Vec<&'static str> = Vec::new();
    for f in FLUID_FIELDS
        .iter()
        .chain(BOUNDARY_FIELDS)
        .chain(STRUCTURE_FIELDS)
    {
        if !out.contains(f) {
            out.push(f);
        }
    }
    out
}

/// Parses a comma-separated `--fields` list, refusing unknown names with
/// the list of valid ones.
pub fn parse_fields(spec: &str) -> Result<Vec<String>, String> {
    let valid = field_names();
    let mut out = Vec::new();
    for name in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        if !valid.contains(&name) {
            return Err(format!(
                "--fields: unknown field `{name}`; valid fields: {}",
                valid.join(", ")
            ));
        }
        out.push(name.to_string());
    }
    if out.is_empty() {
        return Err(format!(
            "--fields: no field named; valid fields: {}",
            valid.join(", ")
        ));
    }
    Ok(out)
}

/// What `export` writes.
#[derive(Clone, Debug)]
pub struct ExportOptions {
    /// Every N-th frame of those in the time window.
    pub every: usize,
    pub encoding: Encoding,
    pub selection: Selection,
    /// Point arrays to write (all when `None`); names from [`field_names`].
    pub fields: Option<Vec<String>>,
    /// Time window, s (inclusive).
    pub from: Option<f64>,
    pub to: Option<f64>,
    /// A progress bar on stderr.
    pub progress: bool,
    /// Worker threads (all cores when `None`).
    pub threads: Option<usize>,
}

impl Default for ExportOptions {
    fn default() -> Self {
        ExportOptions {
            every: 1,
            encoding: Encoding::Raw,
            selection: Selection::All,
            fields: None,
            from: None,
            to: None,
            progress: false,
            threads: None,
        }
    }
}

impl ExportOptions {
    fn keep(&self, fields: &mut Vec<Field>) {
        if let Some(want) = &self.fields {
            fields.retain(|f| want.iter().any(|w| w == f.name));
        }
    }
}

/// What a worker keeps from one frame to the next: the frame read, the
/// file's bytes, the particles chosen and the vertex cell types, so that
/// converting a frame allocates nothing the last one did not.
#[derive(Default)]
pub struct Scratch {
    frame: Frame,
    bytes: Vec<u8>,
    idx: Vec<usize>,
    ones: Vec<u8>,
}

impl Scratch {
    /// `n` vertex cell types (VTK_VERTEX = 1).
    fn vertex_types(ones: &mut Vec<u8>, n: usize) -> &[u8] {
        if ones.len() < n {
            ones.resize(n, 1);
        }
        &ones[..n]
    }
}

/// The `pressure` and `velocity` arrays of the particles `pick` of a
/// frame (all of them for `None`).
fn pressure_velocity<'a>(f: &'a Frame, pick: Option<&'a [usize]>) -> [Field<'a>; 2] {
    [
        Field {
            name: "pressure",
            components: 1,
            values: Values::F64(Cow::Borrowed(&f.pressure)),
            pick,
        },
        Field {
            name: "velocity",
            components: 3,
            values: Values::F64(Cow::Borrowed(f.vel.as_flattened())),
            pick,
        },
    ]
}

/// Writes the `.vtu` of a frame's particles that no body owns
/// (`owned[id]`), with point arrays `pressure` (Pa), `velocity` (m/s),
/// `kind` (0 fluid, 1 wall, 2 dummy), `free_surface` (0/1) and `id`.
/// The arrays are written from the frame's own (gathered when some
/// particles are left out).
fn write_fluid<W: std::io::Write>(
    w: &mut W,
    f: &Frame,
    owned: &[bool],
    opts: &ExportOptions,
    idx: &mut Vec<usize>,
    ones: &mut Vec<u8>,
) -> std::io::Result<u64> {
    idx.clear();
    idx.extend(
        (0..f.id.len())
            .filter(|&i| !owned.get(f.id[i] as usize).copied().unwrap_or(false))
            .filter(|&i| opts.selection == Selection::All || f.kind[i] == 0),
    );
    // All of them, in order: the frame's arrays as they are.
    let pick = (idx.len() < f.id.len()).then_some(&idx[..]);
    let mut fields = Vec::from(pressure_velocity(f, pick));
    for (name, values) in [
        ("kind", Values::U8(Cow::Borrowed(&f.kind))),
        ("free_surface", Values::U8(Cow::Borrowed(&f.free_surface))),
        ("id", Values::U32(Cow::Borrowed(&f.id))),
    ] {
        fields.push(Field {
            name,
            components: 1,
            values,
            pick,
        });
    }
    write_particles(w, f, pick, fields, opts, ones, idx.len())
}

/// Writes the picked particles of a frame as vertices with `fields` (those
/// `opts` keeps).
fn write_particles<W: std::io::Write>(
    w: &mut W,
    f: &Frame,
    pick: Option<&[usize]>,
    mut fields: Vec<Field>,
    opts: &ExportOptions,
    ones: &mut Vec<u8>,
    n: usize,
) -> std::io::Result<u64> {
    opts.keep(&mut fields);
    let points = Field {
        name: "Points",
        components: 3,
        values: Values::F64(Cow::Borrowed(f.pos.as_flattened())),
        pick,
    };
    let g = Grid::vertices(points, fields, Scratch::vertex_types(ones, n));
    write_grid(w, &g, opts.encoding)
}

/// The `.vtu` of a frame's particles that no body owns (`owned[id]`), the
/// fluid series' file (see [`export`]).
pub fn fluid_grid(f: &Frame, owned: &[bool], opts: &ExportOptions) -> Vec<u8> {
    let mut v = Vec::new();
    write_fluid(&mut v, f, owned, opts, &mut Vec::new(), &mut Vec::new())
        .expect("writing to memory");
    v
}

/// The `.vtu` of every particle of a frame (fluid, wall and dummy alike;
/// `Selection::Fluid`: fluid only), the arrays of [`fluid_grid`].
pub fn unstructured_grid(f: &Frame, sel: Selection, encoding: Encoding) -> Vec<u8> {
    let opts = ExportOptions {
        selection: sel,
        encoding,
        ..Default::default()
    };
    fluid_grid(f, &[], &opts)
}

/// Writes the `.vtu` of the bodies' boundary particles of a frame: point
/// arrays `pressure`, `velocity`, `normal` (inward, global: the body-frame
/// normal turned with the body, and a beam's with its node's rotation, as
/// the solver turns it; the body-frame normal when `s` is missing),
/// `kind` (1 wall, 2 dummy), `body` (index in the case), `group` (beam
/// node; -1 elsewhere), `element` (solid hexahedron; -1 elsewhere) and
/// `id`. Fails (writing nothing) if the frame lacks a particle of the map.
fn write_boundary<W: std::io::Write>(
    w: &mut W,
    f: &Frame,
    map: &BoundaryMap,
    s: Option<&StructureFrame>,
    opts: &ExportOptions,
    idx: &mut Vec<usize>,
    ones: &mut Vec<u8>,
) -> Result<u64, BoundaryError> {
    idx.clear();
    for &id in &map.id {
        match f.id.get(id as usize) {
            Some(&x) if x == id => idx.push(id as usize),
            _ => {
                return Err(BoundaryError::Missing(format!(
                    "boundary particle {id} of frames/boundary_map.json is not in the frame"
                )))
            }
        }
    }
    // The body frame -> global rotation of each body (Eq. 17).
    let turn: Vec<Option<Rotation3<f64>>> = (0..map.bodies.len())
        .map(|b| {
            s.and_then(|s| s.bodies.get(b)).map(|bf| {
                let [a, be, t] = bf.euler_angles;
                crate::rigid::RigidBody::from_euler(a, be, t).to_rotation_matrix()
            })
        })
        .collect();
    let normal: Vec<f64> = (0..map.id.len())
        .flat_map(|j| {
            let b = map.body[j] as usize;
            let mut n = Vector3::from(map.normal[j]);
            if let Some(a) = turn.get(b).copied().flatten() {
                let bf = &s.expect("a rotation comes from a structure frame").bodies[b];
                if let Some(r) = usize::try_from(map.group[j])
                    .ok()
                    .and_then(|g| bf.rotation.get(g))
                {
                    n = Rotation3::new(Vector3::from(*r)) * n;
                }
                n = a * n;
            }
            [n.x, n.y, n.z]
        })
        .collect();
    let pick = Some(&idx[..]);
    let mut fields = Vec::from(pressure_velocity(f, pick));
    fields.extend([
        Field::new("normal", 3, Values::F64(normal.into())),
        Field {
            name: "kind",
            components: 1,
            values: Values::U8(Cow::Borrowed(&f.kind)),
            pick,
        },
        Field::new("body", 1, Values::U32(Cow::Borrowed(&map.body))),
        Field::new("group", 1, Values::I64(Cow::Borrowed(&map.group))),
        Field::new("element", 1, Values::I64(Cow::Borrowed(&map.element))),
        Field::new("id", 1, Values::U32(Cow::Borrowed(&map.id))),
    ]);
    write_particles(w, f, pick, fields, opts, ones, idx.len()).map_err(BoundaryError::Io)
}

/// Why the boundary series' file of a frame was not written.
#[derive(Debug)]
enum BoundaryError {
    /// The frame lacks a particle of the map: the frame is skipped.
    Missing(String),
    Io(std::io::Error),
}

/// The `.vtu` of the bodies' boundary particles of a frame (see
/// [`export`]). Fails if the frame lacks a particle of the map.
pub fn boundary_grid(
    f: &Frame,
    map: &BoundaryMap,
    s: Option<&StructureFrame>,
    opts: &ExportOptions,
) -> Result<Vec<u8>, String> {
    let mut v = Vec::new();
    match write_boundary(&mut v, f, map, s, opts, &mut Vec::new(), &mut Vec::new()) {
        Ok(_) => Ok(v),
        Err(BoundaryError::Missing(e)) => Err(e),
        Err(BoundaryError::Io(e)) => Err(e.to_string()),
    }
}

/// The `.vtu` of a structure frame: every body's nodes (deformed,
/// global) with point arrays `displacement` (elastic, body frame),
/// `rotation` (beams), `von_mises` (solids, Pa), `body` (index), and for
/// beams `area` (m²), `second_moment` (m⁴), `mass_per_length` (kg/m),
/// `bending_moment` [T, My, Mz] (N m) and `shear_force` [N, Vy, Vz] (N)
/// (body frame, see [`crate::beam::Beam::section_resultants`]); an array
/// a body lacks is 0 on its nodes. Cells are VTK_HEXAHEDRON, VTK_LINE
/// (beams) or VTK_VERTEX (rigid bodies, at the cg).
pub fn structure_grid(f: &StructureFrame, encoding: Encoding) -> Vec<u8> {
    let mut v = Vec::new();
    write_structure(
        &mut v,
        f,
        &ExportOptions {
            encoding,
            ..Default::default()
        },
    )
    .expect("writing to memory");
    v
}

fn write_structure<W: std::io::Write>(
    w: &mut W,
    f: &StructureFrame,
    opts: &ExportOptions,
) -> std::io::Result<u64> {
    let mut pts = Vec::new();
    let (mut disp, mut rot, mut vm, mut body) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut area, mut inertia, mut mass) = (Vec::new(), Vec::new(), Vec::new());
    let (mut moment, mut shear) = (Vec::new(), Vec::new());
    let (mut conn, mut offs, mut types) = (Vec::new(), Vec::new(), Vec::new());
    let zero3 = [0.0; 3];
    for (k, b) in f.bodies.iter().enumerate() {
        let base = (pts.len() / 3) as i64;
        let n = b.points.len();
        pts.extend(b.points.iter().flatten());
        for i in 0..n {
            disp.extend(b.displacement.get(i).unwrap_or(&zero3));
            rot.extend(b.rotation.get(i).unwrap_or(&zero3));
            vm.push(b.von_mises.get(i).copied().unwrap_or(0.0));
            body.push(k as u32);
            area.push(b.area.get(i).copied().unwrap_or(0.0));
            inertia.push(b.second_moment.get(i).copied().unwrap_or(0.0));
            mass.push(b.mass_per_length.get(i).copied().unwrap_or(0.0));
            moment.extend(b.bending_moment.get(i).unwrap_or(&zero3));
            shear.extend(b.shear_force.get(i).unwrap_or(&zero3));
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
    let scalar = |name, v: Vec<f64>| Field::new(name, 1, Values::F64(v.into()));
    let vector = |name, v: Vec<f64>| Field::new(name, 3, Values::F64(v.into()));
    let mut fields = vec![
        scalar("von_mises", vm),
        vector("displacement", disp),
        vector("rotation", rot),
        Field::new("body", 1, Values::U32(body.into())),
        scalar("area", area),
        scalar("second_moment", inertia),
        scalar("mass_per_length", mass),
        vector("bending_moment", moment),
        vector("shear_force", shear),
    ];
    opts.keep(&mut fields);
    let g = Grid {
        points: vector("Points", pts),
        point_data: fields,
        connectivity: Field::new("connectivity", 1, Values::I64(conn.into())),
        offsets: Field::new("offsets", 1, Values::I64(offs.into())),
        types: Field::new("types", 1, Values::U8(types.into())),
    };
    write_grid(w, &g, opts.encoding)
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

/// The three series, in the order of [`ExportReport::pvds`].
pub const SERIES: [&str; 3] = ["fluid", "boundary", "structure"];

/// What `export` did.
#[derive(Debug, Default)]
pub struct ExportReport {
    /// Output times converted (at least one file written).
    pub frames: usize,
    /// `.vtu` files written, and their bytes.
    pub files: usize,
    /// Worker threads used.
    pub threads: usize,
    pub bytes: u64,
    /// Frames not converted, in whole or in part: the file and why.
    pub skipped: Vec<(PathBuf, String)>,
    /// The collections written (`fluid.pvd`, `boundary.pvd`,
    /// `structure.pvd`, those the run has), with their frame counts.
    pub pvds: Vec<(PathBuf, usize)>,
}

/// Files not converted, and why.
type Skipped = Vec<(PathBuf, String)>;

/// One output time of a run: its particle and structure frame files.
struct Job {
    k: u64,
    time: Option<f64>,
    particles: Option<PathBuf>,
    structure: Option<PathBuf>,
}

/// What converting one output time gave: (series, time, file name) per
/// file written, bytes, and what was skipped.
#[derive(Default)]
struct Done {
    files: Vec<(usize, f64, String)>,
    bytes: u64,
    skipped: Skipped,
}

/// The output times of a run folder with their files, and the skipped
/// ones found on the way: frames being written (temporary files) and
/// particle or structure frames missing their twin.
fn jobs(run_dir: &Path) -> std::io::Result<(Vec<Job>, Skipped)> {
    let fluid = frame::list(run_dir)?;
    let structures = frame::list_structures(run_dir)?;
    let mut skipped = Vec::new();
    let mut by_k = std::collections::BTreeMap::<u64, Job>::new();
    for (k, p) in &fluid {
        by_k.entry(*k)
            .or_insert(Job {
                k: *k,
                time: None,
                particles: None,
                structure: None,
            })
            .particles = Some(p.clone());
    }
    for (k, p) in &structures {
        by_k.entry(*k)
            .or_insert(Job {
                k: *k,
                time: None,
                particles: None,
                structure: None,
            })
            .structure = Some(p.clone());
    }
    let frames = run_dir.join("frames");
    for job in by_k.values_mut() {
        match (&job.particles, &job.structure) {
            (Some(p), _) => {
                if !structures.is_empty() && job.structure.is_none() {
                    skipped.push((
                        frames.join(frame::structure_file_name(job.k)),
                        "missing (the run stopped between the particle and the structure frame): structure series without this frame".into(),
                    ));
                }
                job.time = frame::read_header(p).ok().map(|h| h.1);
            }
            (None, Some(s)) => {
                if !fluid.is_empty() {
                    skipped.push((
                        frames.join(frame::file_name(job.k)),
                        "missing: fluid and boundary series without this frame".into(),
                    ));
                }
                job.time = frame::read_structures(s).ok().map(|f| f.time);
            }
            (None, None) => {}
        }
    }
    for e in std::fs::read_dir(&frames)? {
        let name = e?.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') && name.ends_with(".tmp") {
            skipped.push((
                frames.join(&name),
                "a frame being written (or left half-written by a killed run): not converted"
                    .into(),
            ));
        }
    }
    Ok((by_k.into_values().collect(), skipped))
}

/// Converts one output time into its `.vtu` files, each written straight
/// to a temporary file, which `syncer` syncs and renames.
fn convert(
    job: &Job,
    out_dir: &Path,
    map: Option<&BoundaryMap>,
    owned: &[bool],
    opts: &ExportOptions,
    scratch: &mut Scratch,
    syncer: &frame::Syncer,
) -> std::io::Result<Done> {
    let mut done = Done::default();
    let structure = match &job.structure {
        Some(p) => match frame::read_structures(p) {
            Ok(s) => Some(s),
            Err(e) => {
                done.skipped.push((p.clone(), e.to_string()));
                None
            }
        },
        None => None,
    };
    let file = |series: usize| {
        let name = format!("{}_{:06}.vtu", SERIES[series], job.k);
        (out_dir.join(&name), format!("vtk/{name}"))
    };
    let named = |path: &Path, e: std::io::Error| {
        std::io::Error::new(e.kind(), format!("{}: {e}", path.display()))
    };
    // Writes one file; `Ok(None)`: skipped (nothing left behind).
    let write = |series: usize,
                 time: f64,
                 done: &mut Done,
                 body: &mut dyn FnMut(&mut std::fs::File) -> std::io::Result<u64>|
     -> std::io::Result<()> {
        let (path, rel) = file(series);
        let bytes = syncer
            .write(&path, |w| body(w))
            .map_err(|e| named(&path, e))?;
        done.bytes += bytes;
        done.files.push((series, time, rel));
        Ok(())
    };
    if let Some(p) = &job.particles {
        let Scratch {
            frame: f,
            bytes,
            idx,
            ones,
        } = scratch;
        match frame::read_into(p, bytes, f) {
            Ok(()) => {
                let time = f.time;
                write(0, time, &mut done, &mut |w| {
                    write_fluid(w, f, owned, opts, idx, ones)
                })?;
                if let Some(m) = map {
                    // The map is checked against the frame before a file is made.
                    let missing = m.id.iter().find(|&&id| f.id.get(id as usize) != Some(&id));
                    match missing {
                        Some(id) => done.skipped.push((
                            p.clone(),
                            format!("boundary particle {id} of frames/boundary_map.json is not in the frame"),
                        )),
                        None => write(1, time, &mut done, &mut |w| {
                            write_boundary(w, f, m, structure.as_ref(), opts, idx, ones)
                                .map_err(|e| match e {
                                    BoundaryError::Io(e) => e,
                                    BoundaryError::Missing(m) => std::io::Error::other(m),
                                })
                        })?,
                    }
                }
            }
            Err(e) => done.skipped.push((p.clone(), e.to_string())),
        }
    }
    if let Some(s) = &structure {
        write(2, s.time, &mut done, &mut |w| write_structure(w, s, opts))?;
    }
    Ok(done)
}

/// Writes `RUN/vtk/{fluid,boundary,structure}_NNNNNN.vtu` for the whole
/// frames of a run in the options' time window (every `every`-th of them),
/// in parallel over frames (`threads` workers), and `RUN/fluid.pvd`,
/// `RUN/boundary.pvd` (runs whose bodies have boundary particles:
/// `frames/boundary_map.json`) and `RUN/structure.pvd` (runs with bodies).
/// Frames that cannot be read (a run that is still writing, or was
/// killed) are skipped and reported; the rest is written whole.
pub fn export(run_dir: &Path, opts: &ExportOptions) -> std::io::Result<ExportReport> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()
        .map_err(std::io::Error::other)?;
    let mut rep = pool.install(|| export_frames(run_dir, opts))?;
    rep.threads = pool.current_num_threads();
    Ok(rep)
}

/// Files written and waiting for their sync (see [`frame::Syncer`]).
const SYNC_DEPTH: usize = 4;

fn export_frames(run_dir: &Path, opts: &ExportOptions) -> std::io::Result<ExportReport> {
    let out_dir = run_dir.join("vtk");
    std::fs::create_dir_all(&out_dir)
        .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", out_dir.display())))?;
    let map = frame::read_boundary_map(run_dir)?;
    let mut owned = Vec::new();
    if let Some(m) = &map {
        owned = vec![false; m.id.iter().max().map_or(0, |&x| x as usize + 1)];
        for &id in &m.id {
            owned[id as usize] = true;
        }
    }
    let (all, mut skipped) = jobs(run_dir)?;
    let has = [
        all.iter().any(|j| j.particles.is_some()),
        map.is_some() && all.iter().any(|j| j.particles.is_some()),
        all.iter().any(|j| j.structure.is_some()),
    ];
    let inside = |t: Option<f64>| {
        t.is_none_or(|t| opts.from.is_none_or(|a| t >= a) && opts.to.is_none_or(|b| t <= b))
    };
    let chosen: Vec<Job> = all
        .into_iter()
        .filter(|j| inside(j.time))
        .enumerate()
        .filter(|(n, _)| n % opts.every.max(1) == 0)
        .map(|(_, j)| j)
        .collect();
    let total = chosen.len();
    let progress = Mutex::new((
        0usize,
        0u64,
        crate::progress::Progress::new(!opts.progress, true),
    ));
    let start = std::time::Instant::now();
    let syncer = frame::Syncer::new(SYNC_DEPTH);
    let done: Vec<std::io::Result<Done>> = chosen
        .par_iter()
        .map_init(Scratch::default, |scratch, job| {
            let d = convert(job, &out_dir, map.as_ref(), &owned, opts, scratch, &syncer);
            let mut p = progress.lock().expect("progress lock");
            p.0 += 1;
            if let Ok(d) = &d {
                p.1 += d.bytes;
            }
            let (n, bytes) = (p.0, p.1);
            let mb = bytes as f64 / 1e6;
            p.2.update(n as f64 / total as f64, || {
                format!(
                    "frame {n}/{total}  {mb:.0} MB  {:.0} MB/s",
                    mb / start.elapsed().as_secs_f64().max(1e-9)
                )
            });
            d
        })
        .collect();
    // Every file synced and renamed before the collections name them.
    let synced = syncer.finish();
    progress.lock().expect("progress lock").2.finish();
    synced?;
    let mut rep = ExportReport::default();
    let mut entries: [Vec<(f64, String)>; 3] = Default::default();
    for d in done {
        let d = d?;
        if !d.files.is_empty() {
            rep.frames += 1;
        }
        rep.files += d.files.len();
        rep.bytes += d.bytes;
        for (series, time, name) in d.files {
            entries[series].push((time, name));
        }
        skipped.extend(d.skipped);
    }
    skipped.sort();
    rep.skipped = skipped;
    if rep.files == 0 {
        // Nothing converted: the collections of an earlier export stay.
        return Ok(rep);
    }
    for (series, list) in entries.iter().enumerate() {
        if !has[series] {
            continue;
        }
        let pvd = run_dir.join(format!("{}.pvd", SERIES[series]));
        frame::write_atomic(&pvd, collection(list).as_bytes())
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", pvd.display())))?;
        rep.pvds.push((pvd, list.len()));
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

    /// Across the encoder's 3072-byte blocks: a bit-by-bit encoding of the
    /// same bytes (every length mod 3).
    #[test]
    fn base64_of_long_input_matches_a_bitwise_encoding() {
        for len in [3071, 3072, 3073, 10_000] {
            let bytes: Vec<u8> = (0..len).map(|i| (i * 7 + i / 13) as u8).collect();
            let bits: Vec<u8> = bytes
                .iter()
                .flat_map(|b| (0..8).rev().map(move |k| b >> k & 1))
                .collect();
            let mut want: String = bits
                .chunks(6)
                .map(|c| {
                    let v = c.iter().enumerate().fold(0, |v, (k, &b)| v | b << (5 - k));
                    B64[v as usize] as char
                })
                .collect();
            while !want.len().is_multiple_of(4) {
                want.push('=');
            }
            assert_eq!(base64(&bytes), want, "length {len}");
        }
    }

    /// A small grid with a picked (gathered) array, a counted one and a
    /// stored one reads back the same in every encoding, values bit for
    /// bit (ASCII: shortest round-trip printing).
    #[test]
    fn every_encoding_reads_back_what_was_written() {
        let pos: Vec<f64> = (0..15).map(|i| i as f64 * 0.1 + 1e-17).collect();
        let p = [1.5, -0.0, f64::MIN_POSITIVE, 1e300, std::f64::consts::PI];
        let ids = [7u32, 8, 9, 10, 11];
        let pick = [4usize, 0, 2];
        let types = [1u8; 3];
        for enc in [Encoding::Raw, Encoding::Base64, Encoding::Ascii] {
            let g = Grid::vertices(
                Field::picked("Points", 3, Values::F64(Cow::Borrowed(&pos)), &pick),
                vec![
                    Field::picked("pressure", 1, Values::F64(Cow::Borrowed(&p)), &pick),
                    Field::picked("id", 1, Values::U32(Cow::Borrowed(&ids)), &pick),
                    Field::new("group", 1, Values::I64(vec![-1, 5, 1 << 40].into())),
                ],
                &types,
            );
            let bytes = grid_bytes(&g, enc);
            let v = read_vtu_arrays(&bytes).unwrap_or_else(|e| panic!("{enc:?}: {e}"));
            assert_eq!((v.points, v.cells), (3, 3), "{enc:?}");
            assert_eq!(v.point_names(), ["pressure", "id", "group"]);
            let bits = |x: Vec<f64>| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(v.point_f64("pressure").unwrap()),
                bits(vec![p[4], p[0], p[2]])
            );
            assert_eq!(
                v.get("PointData", "id").unwrap().values,
                Values::U32(vec![11, 7, 9].into())
            );
            assert_eq!(
                v.get("PointData", "group").unwrap().values,
                Values::I64(vec![-1, 5, 1 << 40].into())
            );
            let want: Vec<f64> = pick
                .iter()
                .flat_map(|&i| pos[3 * i..3 * i + 3].to_vec())
                .collect();
            assert_eq!(
                bits(v.get("Points", "Points").unwrap().values.to_f64()),
                bits(want)
            );
            assert_eq!(
                v.get("Cells", "connectivity").unwrap().values,
                Values::I64(vec![0, 1, 2].into())
            );
            assert_eq!(
                v.get("Cells", "offsets").unwrap().values,
                Values::I64(vec![1, 2, 3].into())
            );
            assert_eq!(
                v.get("Cells", "types").unwrap().values,
                Values::U8(vec![1, 1, 1].into())
            );
        }
    }

    /// Arrays longer than the write buffer (several flushes) and than a
    /// gathering piece come back whole from the raw encoding.
    #[test]
    fn raw_arrays_longer_than_the_buffer_come_back_whole() {
        let n = OUT_BUFFER / 8 + 3 * PIECE + 5;
        let x: Vec<f64> = (0..3 * n).map(|i| i as f64).collect();
        let pick: Vec<usize> = (0..n).rev().collect();
        let types = vec![1u8; n];
        let g = Grid::vertices(
            Field::new("Points", 3, Values::F64(Cow::Borrowed(&x))),
            vec![Field::picked(
                "velocity",
                3,
                Values::F64(Cow::Borrowed(&x)),
                &pick,
            )],
            &types,
        );
        let mut out = Vec::new();
        let written = write_grid(&mut out, &g, Encoding::Raw).unwrap();
        assert_eq!(written as usize, out.len());
        let v = read_vtu_arrays(&out).unwrap();
        assert_eq!(v.get("Points", "Points").unwrap().values.to_f64(), x);
        let back = v.point_f64("velocity").unwrap();
        assert_eq!(&back[..3], &x[3 * (n - 1)..]);
        assert_eq!(&back[3 * n - 3..], &x[..3]);
        let conn = v.get("Cells", "connectivity").unwrap().values.to_f64();
        assert_eq!(conn.len(), n);
        assert_eq!(conn[n - 1], (n - 1) as f64);
    }
}
