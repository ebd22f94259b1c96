//! Polars CSV scanning with explicit schemas, and precise diagnostics when a file is bad.
//!
//! Files are read with polars' eager, public CSV reader ([`CsvReader`]): an explicit schema
//! (every column typed, the unneeded ones as text), a projection onto the needed columns,
//! nothing inferred. A file without quote characters is memory-mapped and its body split at
//! line ends into chunks that are parsed in parallel, each chunk by its own reader from
//! memory; a file with a `"` anywhere is read whole by one reader that knows about quoted
//! fields and newlines. When polars rejects a file, a slow
//! row-by-row pass with the `csv` crate finds the first bad cell so the error can name its
//! row and column (polars' own messages often cannot).

use std::fs::File;
use std::io::{BufRead, BufReader, Cursor};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use polars::prelude::*;
use rayon::prelude::*;

use crate::error::IngestError;

/// Type of a needed column.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Int,
    Float,
    Str,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct ColSpec {
    pub name: &'static str,
    pub kind: Kind,
}

pub(crate) const fn int(name: &'static str) -> ColSpec {
    ColSpec {
        name,
        kind: Kind::Int,
    }
}
pub(crate) const fn float(name: &'static str) -> ColSpec {
    ColSpec {
        name,
        kind: Kind::Float,
    }
}
pub(crate) const fn string(name: &'static str) -> ColSpec {
    ColSpec {
        name,
        kind: Kind::Str,
    }
}

/// Reads the header line of a CSV file (BOM and CR stripped).
pub(crate) fn read_header(path: &Path) -> Result<Vec<String>, IngestError> {
    let f = File::open(path).map_err(|source| IngestError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let mut line = String::new();
    let mut rd = BufReader::new(f);
    let n = rd.read_line(&mut line).map_err(|e| match e.kind() {
        std::io::ErrorKind::InvalidData => IngestError::file(path, "header is not valid UTF-8"),
        _ => IngestError::Io {
            file: path.to_path_buf(),
            source: e,
        },
    })?;
    if n == 0 || line.trim().is_empty() {
        return Err(IngestError::file(path, "empty file (no header line)"));
    }
    let line = line.trim_start_matches('\u{feff}');
    Ok(line
        .trim_end_matches(['\n', '\r'])
        .split(',')
        .map(|s| s.trim().to_string())
        .collect())
}

/// Scans `path` and returns a DataFrame holding exactly `cols`, in file row order, with no
/// nulls and (for float columns) only finite values.
pub(crate) fn scan(path: &Path, cols: &[ColSpec]) -> Result<DataFrame, IngestError> {
    let header = read_header(path)?;
    for c in cols {
        if !header.iter().any(|h| h == c.name) {
            return Err(IngestError::MissingColumn {
                file: path.to_path_buf(),
                column: c.name.to_string(),
            });
        }
    }
    let mut seen = std::collections::HashSet::new();
    if let Some(dup) = header.iter().find(|h| !seen.insert(h.as_str())) {
        return Err(IngestError::file(path, format!("duplicate column `{dup}`")));
    }
    let schema: Schema = header
        .iter()
        .map(|h| {
            let dtype = match cols.iter().find(|c| c.name == h) {
                Some(c) => match c.kind {
                    Kind::Int => DataType::Int64,
                    Kind::Float => DataType::Float64,
                    Kind::Str => DataType::String,
                },
                None => DataType::String,
            };
            Field::new(h.as_str().into(), dtype)
        })
        .collect();
    let mut projection: Vec<usize> = cols
        .iter()
        .filter_map(|c| header.iter().position(|h| h == c.name))
        .collect();
    projection.sort_unstable();
    let parsed =
        read_file(path, Arc::new(schema), Arc::new(projection))?.and_then(|(df, finite)| {
            let finite: Vec<(PlSmallStr, bool)> = df
                .get_column_names_owned()
                .into_iter()
                .zip(finite)
                .collect();
            Ok((df.select(cols.iter().map(|c| c.name))?, finite))
        });
    let (df, finite) = match parsed {
        Ok(read) => read,
        Err(e) => {
            return Err(diagnose(path, &header, cols)
                .unwrap_or_else(|| IngestError::file(path, format!("cannot parse: {e}"))));
        }
    };
    if df.height() == 0 {
        return Err(IngestError::file(path, "no data rows"));
    }
    for c in cols {
        // only a column in which the reading saw a non-finite value is searched for it
        let finite = finite
            .iter()
            .find(|(name, _)| name == c.name)
            .is_some_and(|&(_, ok)| ok);
        let column = df
            .column(c.name)
            .map_err(|e| IngestError::file(path, e.to_string()))?;
        if column.null_count() > 0 {
            let s = column.as_materialized_series();
            let idx = s
                .is_null()
                .iter()
                .position(|v| v == Some(true))
                .unwrap_or(0);
            return Err(IngestError::cell(path, idx + 1, c.name, "missing value"));
        }
        if !finite {
            let ca = column
                .f64()
                .map_err(|e| IngestError::file(path, e.to_string()))?;
            if let Some(idx) = ca.into_no_null_iter().position(|v| !v.is_finite()) {
                return Err(IngestError::cell(
                    path,
                    idx + 1,
                    c.name,
                    "not a finite number",
                ));
            }
        }
    }
    Ok(df)
}

/// A frame as read, and whether each of its columns holds only finite values.
type Parsed = (DataFrame, Vec<bool>);

/// Reads the CSV file at `path` (a header line, then the body) with `schema`, keeping the
/// columns of `projection` (sorted indices into `schema`), and whether each column read
/// holds only finite values (see [`finite_columns`]). The outer error is an I/O failure;
/// the inner one polars' verdict on the text.
///
/// The file is memory-mapped (no copy, no fresh pages). Without any `"` in it, a chunk
/// boundary is simply the next `\n`, so the body is split into chunks handed out from the
/// caller's rayon pool, one reader each. polars' reader finds its own work pieces in a
/// serial, scalar line-counting pass (about a third of the CPU time of a highD read); over
/// the whole file that pass would come before any parsing, per chunk it runs in parallel.
/// A file with a `"` is read whole, quote-aware, by one reader.
fn read_file(
    path: &Path,
    schema: SchemaRef,
    projection: Arc<Vec<usize>>,
) -> Result<PolarsResult<Parsed>, IngestError> {
    let file = File::open(path).map_err(|source| IngestError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    // SAFETY: the map is read-only and dropped before this function returns; like polars'
    // own file reader, it relies on nobody truncating the file while it is being read.
    let map = unsafe { memmap2::Mmap::map(&file) }
        .map_err(|e| IngestError::file(path, format!("cannot map: {e}")))?;
    let bytes: &[u8] = &map;
    let body_at = memchr::memchr(b'\n', bytes).map_or(bytes.len(), |p| p + 1);
    let (head, body) = bytes.split_at(body_at);
    let quoted = || {
        read_csv(bytes, true, Some(b'"'), None, &schema, &projection).map(|df| {
            let finite = finite_columns(&df);
            (df, finite)
        })
    };
    Ok(if head.contains(&b'"') {
        quoted()
    } else {
        read_body_chunks(body, &schema, &projection).unwrap_or_else(quoted)
    })
}

/// One public polars CSV reader over `bytes` in memory: explicit schema and projection,
/// no inference, no error on an empty body (the caller reports "no data rows" itself).
fn read_csv(
    bytes: &[u8],
    has_header: bool,
    quote_char: Option<u8>,
    n_threads: Option<usize>,
    schema: &SchemaRef,
    projection: &Arc<Vec<usize>>,
) -> PolarsResult<DataFrame> {
    CsvReadOptions::default()
        .with_has_header(has_header)
        .with_schema(Some(schema.clone()))
        .with_projection(Some(projection.clone()))
        .with_raise_if_empty(false)
        .with_n_threads(n_threads)
        .map_parse_options(|o| {
            // polars' parser itself ignores the fields after the last projected one when
            // only some columns are read; saying so keeps it from also checking the field
            // count of a headerless chunk's first line, so that every line of a file gets
            // the same rule wherever the chunk boundaries fall
            o.with_quote_char(quote_char)
                .with_truncate_ragged_lines(projection.len() < schema.len())
        })
        .into_reader_with_file_handle(Cursor::new(bytes))
        .finish()
}

/// Parses a CSV body (no header), split at line ends into chunks that are parsed in
/// parallel (handed out from the rayon pool the caller runs on), each by its own reader;
/// the chunks' frames are stacked in file order (one or more chunks each, see [`Rows`]).
/// Each chunk's columns are checked for finite values right after parsing, while they are
/// still in cache (a pass over the whole frame afterwards reads them back from memory).
/// `None` if the body has a `"` anywhere: each chunk looks for one before parsing (in
/// parallel, rather than a serial pass over the whole file first), and once one has been
/// seen the chunks not yet parsed are skipped.
fn read_body_chunks(
    body: &[u8],
    schema: &SchemaRef,
    projection: &Arc<Vec<usize>>,
) -> Option<PolarsResult<Parsed>> {
    let bounds = chunk_bounds(body);
    let quote_seen = AtomicBool::new(false);
    let parts: Vec<Option<PolarsResult<Parsed>>> = bounds
        .par_windows(2)
        .map(|w| {
            let chunk = &body[w[0]..w[1]];
            // memchr's vector search: the standard library's scans a word at a time
            if quote_seen.load(Ordering::Relaxed) || memchr::memchr(b'"', chunk).is_some() {
                quote_seen.store(true, Ordering::Relaxed);
                return None;
            }
            Some(
                read_csv(chunk, false, None, Some(1), schema, projection).map(|df| {
                    let finite = finite_columns(&df);
                    (df, finite)
                }),
            )
        })
        .collect();
    if quote_seen.into_inner() {
        return None;
    }
    Some(stack(parts.into_iter().flatten(), schema, projection))
}

/// The chunks' frames stacked in order (the empty frame of the projection for none), and
/// whether each column is finite in all of them.
fn stack(
    parts: impl Iterator<Item = PolarsResult<Parsed>>,
    schema: &Schema,
    projection: &[usize],
) -> PolarsResult<Parsed> {
    let mut out: Option<Parsed> = None;
    for part in parts {
        let (df, finite) = part?;
        match &mut out {
            None => out = Some((df, finite)),
            Some((acc, all)) => {
                acc.vstack_mut_owned(df)?;
                all.iter_mut().zip(finite).for_each(|(a, f)| *a &= f);
            }
        }
    }
    Ok(out.unwrap_or_else(|| {
        let df = DataFrame::empty_with_schema(&projected_schema(schema, projection));
        let finite = vec![true; df.width()];
        (df, finite)
    }))
}

/// Whether each column of `df` holds only finite values (true for a column that is not
/// floating-point). Without an early exit, so that the loop vectorises; the values under
/// nulls count too, which can only make the caller look for a bad value it will not find.
fn finite_columns(df: &DataFrame) -> Vec<bool> {
    df.columns()
        .iter()
        .map(|c| {
            c.f64().map_or(true, |ca| {
                ca.downcast_iter()
                    .all(|a| a.values().iter().fold(true, |all, v| all & v.is_finite()))
            })
        })
        .collect()
}

fn projected_schema(schema: &Schema, projection: &[usize]) -> Schema {
    projection
        .iter()
        .filter_map(|&i| schema.get_at_index(i))
        .map(|(name, dtype)| Field::new(name.clone(), dtype.clone()))
        .collect()
}

/// Offsets that split `body` into chunks of about [`chunk_target`] bytes, each ending just
/// after a `\n` (the last one at the end of `body`); `[0]` for an empty body.
fn chunk_bounds(body: &[u8]) -> Vec<usize> {
    let target = chunk_target(body.len());
    let mut bounds = vec![0];
    let mut pos = 0;
    while body.len() - pos > target {
        match memchr::memchr(b'\n', &body[pos + target..]) {
            Some(k) if pos + target + k + 1 < body.len() => {
                pos += target + k + 1;
                bounds.push(pos);
            }
            _ => break,
        }
    }
    if !body.is_empty() {
        bounds.push(body.len());
    }
    bounds
}

/// Chunk size: a few chunks per thread so that work stealing balances files of different
/// sizes, at most a few MiB so a chunk's text and columns stay in cache. Debug and unit-test
/// builds use tiny chunks so that the tests cross many chunk boundaries.
fn chunk_target(len: usize) -> usize {
    let min = if cfg!(debug_assertions) || cfg!(test) {
        256
    } else {
        256 << 10
    };
    let per_thread = len.div_ceil(4 * rayon::current_num_threads().max(1));
    per_thread.clamp(min, 4 << 20)
}

/// Row-by-row check of a file polars rejected: the first malformed record or cell.
fn diagnose(path: &Path, header: &[String], cols: &[ColSpec]) -> Option<IngestError> {
    let mut rd = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(true)
        .from_path(path)
        .ok()?;
    let idx: Vec<(usize, ColSpec)> = cols
        .iter()
        .filter_map(|c| header.iter().position(|h| h == c.name).map(|k| (k, *c)))
        .collect();
    for (i, rec) in rd.byte_records().enumerate() {
        let row = i + 1;
        let rec = match rec {
            Ok(r) => r,
            Err(e) => return Some(IngestError::cell(path, row, "-", e.to_string())),
        };
        if rec.len() != header.len() {
            let column = header.get(rec.len()).map_or("-", |s| s.as_str());
            return Some(IngestError::cell(
                path,
                row,
                column,
                format!("expected {} fields, found {}", header.len(), rec.len()),
            ));
        }
        for (k, c) in &idx {
            let raw = &rec[*k];
            let Ok(text) = std::str::from_utf8(raw) else {
                return Some(IngestError::cell(path, row, c.name, "not valid UTF-8"));
            };
            let text = text.trim();
            let ok = match c.kind {
                Kind::Int => text.parse::<i64>().is_ok(),
                Kind::Float => text.parse::<f64>().is_ok(),
                Kind::Str => true,
            };
            if text.is_empty() {
                return Some(IngestError::cell(path, row, c.name, "missing value"));
            }
            if !ok {
                let what = if c.kind == Kind::Int {
                    "an integer"
                } else {
                    "a number"
                };
                return Some(IngestError::cell(
                    path,
                    row,
                    c.name,
                    format!("`{}` is not {what}", truncate(text, 40)),
                ));
            }
        }
    }
    None
}

fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_string()
    } else {
        s.chars().take(n).collect::<String>() + "…"
    }
}

/// A float column as a slice (the scan guarantees no nulls).
pub(crate) fn f64s(df: &DataFrame, name: &str) -> Vec<f64> {
    let ca = df
        .column(name)
        .and_then(|c| c.f64())
        .expect("scanned column");
    let mut out = Vec::with_capacity(ca.len());
    for arr in ca.downcast_iter() {
        out.extend_from_slice(arr.values());
    }
    out
}

/// An integer column as a vector (the scan guarantees no nulls).
pub(crate) fn i64s(df: &DataFrame, name: &str) -> Vec<i64> {
    let ca = df
        .column(name)
        .and_then(|c| c.i64())
        .expect("scanned column");
    let mut out = Vec::with_capacity(ca.len());
    for arr in ca.downcast_iter() {
        out.extend_from_slice(arr.values());
    }
    out
}

/// Row positions of a scanned frame whose columns are read in place, chunk by chunk (the
/// scan yields one or more chunks per parsed piece of the file; copying every column into one
/// vector cost more than the row loop that reads them).
pub(crate) struct Rows {
    /// First row of each chunk.
    starts: Vec<usize>,
}

impl Rows {
    /// Aligns the chunks of all columns of `df` (a no-op for a scanned frame) and records
    /// where each chunk starts.
    pub(crate) fn of(df: &mut DataFrame) -> Self {
        df.align_chunks();
        let mut starts = Vec::new();
        let mut at = 0;
        if let Some(c) = df.columns().first() {
            for len in c.as_materialized_series().chunk_lengths() {
                starts.push(at);
                at += len;
            }
        }
        if starts.is_empty() {
            starts.push(0);
        }
        Self { starts }
    }
    /// (chunk, index within the chunk) of row `r`, which lies in chunk `k` or a later
    /// one: rows visited in ascending order mostly stay in their chunk or step to the
    /// next, which costs no search.
    #[inline]
    pub(crate) fn locate_from(&self, k: usize, r: usize) -> (usize, usize) {
        let k = match self.starts.get(k + 1) {
            Some(&next) if next <= r => k + self.starts[k + 1..].partition_point(|&s| s <= r),
            _ => k,
        };
        (k, r - self.starts[k])
    }
}

/// A scanned column read in place, one slice per chunk (see [`Rows`]).
pub(crate) struct Parts<'a, T>(pub(crate) Vec<&'a [T]>);

impl<'a, T> Parts<'a, T> {
    /// Rows `from..from + len` of chunk `k`.
    #[inline]
    pub(crate) fn run(&self, k: usize, from: usize, len: usize) -> &'a [T] {
        &self.0[k][from..from + len]
    }
}

/// A float column in place (the scan guarantees no nulls).
pub(crate) fn f64_parts<'a>(df: &'a DataFrame, name: &str) -> Parts<'a, f64> {
    let ca = df
        .column(name)
        .and_then(|c| c.f64())
        .expect("scanned column");
    Parts(ca.downcast_iter().map(|a| &a.values()[..]).collect())
}

/// An integer column in place (the scan guarantees no nulls).
pub(crate) fn i64_parts<'a>(df: &'a DataFrame, name: &str) -> Parts<'a, i64> {
    let ca = df
        .column(name)
        .and_then(|c| c.i64())
        .expect("scanned column");
    Parts(ca.downcast_iter().map(|a| &a.values()[..]).collect())
}

/// A string column as owned strings.
pub(crate) fn strs(df: &DataFrame, name: &str) -> Vec<String> {
    let ca = df
        .column(name)
        .and_then(|c| c.str())
        .expect("scanned column");
    ca.iter().map(|s| s.unwrap_or("").to_string()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_schema() -> Schema {
        [
            ("a", DataType::Int64),
            ("b", DataType::Float64),
            ("skip", DataType::String),
            ("c", DataType::Int64),
            ("s", DataType::String),
        ]
        .into_iter()
        .map(|(n, t)| Field::new(n.into(), t))
        .collect()
    }

    /// Text variants: chunk boundaries, a missing final newline, CRLF, ragged and empty rows,
    /// bad values, quoted fields (with separators, newlines and escaped quotes inside).
    fn variants() -> Vec<String> {
        let header = "a,b,skip,c,s\n";
        let mut body = String::new();
        for i in 0..3000 {
            body += &format!("{i},{}.25,zz{i},{},x{}\n", i / 2, -i, i % 7);
        }
        let mut quoted = String::new();
        for i in 0..500 {
            quoted += &format!("{i},{}.5,\"z,{i}\n\",{},\"q\"\"{}\"\n", i / 2, -i, i % 7);
        }
        vec![
            format!("{header}{body}"),
            format!("{header}{}", body.trim_end()),
            format!("{header}{}", body.replace('\n', "\r\n")),
            format!("{header}{body}5,1.0\n"),
            format!("{header}{body}1,2,3,4,5,6,7\n"),
            format!("{header}1,abc,x,3,y\n"),
            format!("{header}1,,x,3,y\n"),
            format!("{header}1,2.0,x,3,\n"),
            header.to_string(),
            format!("{header}{quoted}"),
            format!("{header}{}", quoted.trim_end()),
            format!("{header}{body}{quoted}"),
            format!("{header}{quoted}\"7\",\"1.5\",x,\"3\",y\n"),
            format!("\"a\",\"b\",skip,c,s\n{body}"),
            format!("{header}{}", body.replace('\n', "\r\n") + &quoted),
        ]
    }

    /// An unterminated quote swallows the rest of the file, so the needed columns after it
    /// are missing: an error naming the file, whether some or all columns are read.
    #[test]
    fn an_unterminated_quote_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(
            &path,
            "a,b,skip,c,s\n1,2.0,x,3,y\n1,2.0,\"unterminated,3,y\n",
        )
        .unwrap();
        for cols in [
            &[int("a"), int("c")][..],
            &[int("a"), float("b"), int("c"), string("s")],
        ] {
            let e = scan(&path, cols).unwrap_err();
            assert!(e.to_string().contains("t.csv"), "{e}");
        }
    }

    /// A blank line in the body is a row of nulls to polars (the `csv` crate skips it), so
    /// the scan reports it as a missing value on that row, quoted file or not.
    #[test]
    fn a_blank_line_is_a_row_of_nulls() {
        let header = "a,b,skip,c,s\n";
        let row = "1,2.5,x,3,y\n";
        for (text, blank_row) in [
            (format!("{header}{}\n", row.repeat(300)), 301),
            (format!("{header}{}\n{row}", row.repeat(7)), 8),
            (
                format!("{header}{}\n", row.repeat(30) + "1,2.5,\"q,\",3,y\n"),
                32,
            ),
        ] {
            let (got, _) = read_and_reference(&text, &[0, 1, 3, 4]);
            let got = got.expect("read");
            assert!(got.iter().all(|c| c.len() >= blank_row));
            assert_eq!(got[0][blank_row - 1], Cell::Int(None));
            assert_eq!(got[3][blank_row - 1], Cell::Str(None));
            let dir = tempfile::tempdir().unwrap();
            let path = dir.path().join("t.csv");
            std::fs::write(&path, &text).unwrap();
            match scan(&path, &[int("a"), float("b")]) {
                Err(IngestError::Cell {
                    row,
                    column,
                    message,
                    ..
                }) => assert_eq!(
                    (row, column.as_str(), message.as_str()),
                    (blank_row, "a", "missing value")
                ),
                other => panic!("{other:?}"),
            }
        }
    }

    /// One typed cell of the reference reading: `None` is a null.
    #[derive(Debug, Clone, PartialEq)]
    enum Cell {
        Int(Option<i64>),
        Float(Option<f64>),
        Str(Option<String>),
    }

    /// The reference reader: the `csv` crate's RFC 4180 parser (quotes, CRLF), then each
    /// projected field typed by the standard library's parsers. An empty field is a null, so
    /// are the missing fields of a short record (polars' rule; the scan then reports the
    /// first null of a needed column as a missing value); the extra fields of a long record
    /// are ignored when only some columns are read and an error otherwise (polars' rule
    /// too). `None` when the text is not a valid table of `schema`.
    fn reference(text: &[u8], schema: &Schema, projection: &[usize]) -> Option<Vec<Vec<Cell>>> {
        let mut rd = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(true)
            .from_reader(text);
        let mut cols: Vec<Vec<Cell>> = vec![Vec::new(); projection.len()];
        for rec in rd.records() {
            let rec = rec.ok()?;
            if rec.len() > schema.len() && projection.len() == schema.len() {
                return None;
            }
            for (out, &k) in cols.iter_mut().zip(projection) {
                let raw = rec.get(k).unwrap_or("");
                let cell = match schema.get_at_index(k)?.1 {
                    DataType::Int64 => Cell::Int(match raw {
                        "" => None,
                        v => Some(v.parse().ok()?),
                    }),
                    DataType::Float64 => Cell::Float(match raw {
                        "" => None,
                        v => Some(v.parse().ok()?),
                    }),
                    _ => Cell::Str((!raw.is_empty()).then(|| raw.to_string())),
                };
                out.push(cell);
            }
        }
        Some(cols)
    }

    /// The same frame as [`Cell`]s.
    fn cells(df: &DataFrame) -> Vec<Vec<Cell>> {
        df.columns()
            .iter()
            .map(|c| match c.dtype() {
                DataType::Int64 => c.i64().unwrap().iter().map(Cell::Int).collect(),
                DataType::Float64 => c.f64().unwrap().iter().map(Cell::Float).collect(),
                _ => c
                    .str()
                    .unwrap()
                    .iter()
                    .map(|v| Cell::Str(v.map(str::to_string)))
                    .collect(),
            })
            .collect()
    }

    /// A field of column kind `kind` (0 int, 1 float, 2 text) in CSV text, from `pick`.
    fn field(kind: usize, pick: (u8, i64, bool)) -> String {
        let (style, v, quote) = pick;
        let text = match (kind, style % 8) {
            (_, 0) => String::new(),
            (0, _) => v.to_string(),
            (1, 1) => format!("{:e}", v as f64 / 64.0),
            (1, _) => format!("{}", v as f64 / 8.0),
            (_, 1) => format!("x,{v}"),
            (_, 2) => format!("line\nbreak{v}"),
            (_, 3) => format!("say \"{v}\""),
            (_, _) => format!("t{v}"),
        };
        let needs = text.contains([',', '\n', '"']);
        if needs || (quote && !text.is_empty()) {
            format!("\"{}\"", text.replace('"', "\"\""))
        } else {
            text
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 160,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0xC5F),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Whatever the text (quoted or not, CRLF or LF, final newline or not, a bad cell
        /// or a ragged row somewhere), the reader returns what the reference reader reads,
        /// or fails where the reference finds no valid table.
        #[test]
        fn reads_like_the_reference_parser(
            rows in proptest::collection::vec(
                proptest::collection::vec(
                    (0u8..8, -100_000i64..100_000, proptest::prelude::any::<bool>()),
                    5,
                ),
                0..400,
            ),
            crlf in proptest::prelude::any::<bool>(),
            final_newline in proptest::prelude::any::<bool>(),
            defect in proptest::option::of((0usize..400, 0u8..3)),
            all_columns in proptest::prelude::any::<bool>(),
        ) {
            let kinds = [0, 1, 2, 0, 2];
            let mut lines = vec!["a,b,skip,c,s".to_string()];
            for row in &rows {
                let f: Vec<String> = row
                    .iter()
                    .zip(kinds)
                    .map(|(&p, k)| field(k, p))
                    .collect();
                lines.push(f.join(","));
            }
            if let Some((at, what)) = defect
                && lines.len() > 1
            {
                let at = 1 + at % (lines.len() - 1);
                match what {
                    0 => lines[at] = "1,2.5,x".to_string(),
                    1 => lines[at] += ",extra",
                    _ => lines[at] = "1,oops,x,3,y".to_string(),
                }
            }
            let eol = if crlf { "\r\n" } else { "\n" };
            let mut text = lines.join(eol);
            if final_newline {
                text += eol;
            }
            let projection: &[usize] = if all_columns { &[0, 1, 2, 3, 4] } else { &[0, 1, 3, 4] };
            let (got, want) = read_and_reference(&text, projection);
            proptest::prop_assert!(
                got == want,
                "{}; text:\n{}",
                first_difference(&got, &want),
                text
            );
        }
    }

    /// Where two readings part (a short message, not the whole tables).
    fn first_difference(got: &Option<Vec<Vec<Cell>>>, want: &Option<Vec<Vec<Cell>>>) -> String {
        match (got, want) {
            (Some(g), Some(w)) => {
                for (k, (a, b)) in g.iter().zip(w).enumerate() {
                    if a.len() != b.len() {
                        return format!("column {k}: {} rows read, {} expected", a.len(), b.len());
                    }
                    if let Some(r) = (0..a.len()).find(|&r| a[r] != b[r]) {
                        return format!(
                            "column {k}, row {r}: {:?} read, {:?} expected",
                            a[r], b[r]
                        );
                    }
                }
                "same".to_string()
            }
            (g, w) => format!("read ok: {}, expected ok: {}", g.is_some(), w.is_some()),
        }
    }

    /// (what [`read_file`] reads, what the reference reads) from `text` as a file, the
    /// columns `projection` of [`test_schema`]; `None` for a failure.
    #[allow(clippy::type_complexity)]
    fn read_and_reference(
        text: &str,
        projection: &[usize],
    ) -> (Option<Vec<Vec<Cell>>>, Option<Vec<Vec<Cell>>>) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.csv");
        std::fs::write(&path, text).unwrap();
        let schema = test_schema();
        let got = read_file(
            &path,
            Arc::new(schema.clone()),
            Arc::new(projection.to_vec()),
        )
        .unwrap()
        .ok()
        .map(|(df, _)| cells(&df));
        (got, reference(text.as_bytes(), &schema, projection))
    }

    /// The corner cases, one by one, reading some and all columns: both quote-free chunked
    /// and quoted whole-file reads.
    #[test]
    fn variants_read_like_the_reference_parser() {
        let mut ok = 0;
        for projection in [&[0, 1, 3, 4][..], &[0, 1, 2, 3, 4]] {
            for (k, text) in variants().iter().enumerate() {
                let (got, want) = read_and_reference(text, projection);
                assert!(
                    got == want,
                    "variant {k}, columns {projection:?}: {}",
                    first_difference(&got, &want)
                );
                ok += usize::from(got.is_some());
            }
        }
        // and the variants are not all failures
        assert!(ok >= 20, "{ok} variants read");
    }

    #[test]
    fn chunks_end_at_line_ends() {
        let body: Vec<u8> = (0..5000)
            .flat_map(|i| format!("{i},1\n").into_bytes())
            .collect();
        let b = chunk_bounds(&body);
        assert!(b.len() > 3, "debug builds use small chunks");
        assert_eq!((b[0], *b.last().unwrap()), (0, body.len()));
        assert!(b[1..].iter().all(|&p| body[p - 1] == b'\n'));
        assert_eq!(chunk_bounds(b""), vec![0]);
    }
}
