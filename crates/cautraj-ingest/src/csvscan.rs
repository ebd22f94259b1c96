//! Polars CSV scanning with explicit schemas, and precise diagnostics when a file is bad.
//!
//! The fast path is a lazy polars scan that materialises only the needed columns. When
//! polars rejects a file, a slow row-by-row pass with the `csv` crate finds the first bad
//! cell so the error can name its row and column (polars' own messages often cannot).

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::sync::Arc;

use polars::polars_utils::mmap::MMapSemaphore;
use polars::prelude::_csv_read_internal::{read_chunk, validate_utf8};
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
    // memory-mapped like polars' own scan does (no copy of the file, no fresh pages)
    let file = File::open(path).map_err(|source| IngestError::Io {
        file: path.to_path_buf(),
        source,
    })?;
    let map = MMapSemaphore::new_from_file(&file)
        .map_err(|e| IngestError::file(path, format!("cannot map: {e}")))?;
    let bytes: &[u8] = map.as_ref();
    let mut projection: Vec<usize> = cols
        .iter()
        .filter_map(|c| header.iter().position(|h| h == c.name))
        .collect();
    projection.sort_unstable();
    let parsed = match parse_direct(bytes, &schema, &projection) {
        Some(parsed) => parsed.and_then(|df| df.select(cols.iter().map(|c| c.name))),
        None => {
            drop(map);
            scan_lazy(path, schema)?
                .select(cols.iter().map(|c| col(c.name)).collect::<Vec<_>>())
                .collect()
        }
    };
    let df = match parsed {
        Ok(df) => df,
        Err(e) => {
            return Err(diagnose(path, &header, cols)
                .unwrap_or_else(|| IngestError::file(path, format!("cannot parse: {e}"))));
        }
    };
    if df.height() == 0 {
        return Err(IngestError::file(path, "no data rows"));
    }
    for c in cols {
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
        if c.kind == Kind::Float {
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

/// polars' lazy CSV scan of `path` with `schema` (files with quote characters).
fn scan_lazy(path: &Path, schema: Schema) -> Result<LazyFrame, IngestError> {
    let Some(path_str) = path.to_str() else {
        return Err(IngestError::file(path, "path is not valid UTF-8"));
    };
    LazyCsvReader::new(PlRefPath::new(path_str))
        .with_has_header(true)
        .with_schema(Some(Arc::new(schema)))
        .finish()
        .map_err(|e| IngestError::file(path, e.to_string()))
}

/// Parses the body of an in-memory CSV file with polars' chunk parser, the body split at
/// line ends into chunks that are parsed in parallel on the rayon pool the caller runs on.
///
/// This is what polars' lazy CSV source does, minus its serial line-counting pass (a
/// scalar loop on stable Rust, about a third of the CPU time of a highD read): without
/// quote characters a chunk boundary is simply the next `\n`, and each chunk counts its
/// own lines (a vectorised loop) for the same row-count check polars makes. Files with a
/// `"` anywhere return `None` and take the lazy scan, which knows about quoted newlines.
fn parse_direct(
    bytes: &[u8],
    schema: &Schema,
    projection: &[usize],
) -> Option<PolarsResult<DataFrame>> {
    let body = match bytes.iter().position(|&b| b == b'\n') {
        Some(p) => &bytes[p + 1..],
        None => &[],
    };
    if bytes[..bytes.len() - body.len()].contains(&b'"') {
        return None;
    }
    let bounds = chunk_bounds(body);
    let parse_options = CsvParseOptions::default();
    let check_utf8 = schema.iter_fields().any(|f| f.dtype().is_string());
    let last = bounds.len().saturating_sub(2);
    let parts: Vec<Option<PolarsResult<DataFrame>>> = bounds
        .par_windows(2)
        .enumerate()
        .map(|(k, w)| {
            let chunk = &body[w[0]..w[1]];
            let (newlines, quotes) = count_newlines_and_quotes(chunk);
            if quotes {
                return None;
            }
            let unterminated = k == last && chunk.last().is_some_and(|&b| b != b'\n');
            let n_lines = newlines + usize::from(unterminated);
            Some(parse_chunk(
                chunk,
                n_lines,
                &parse_options,
                schema,
                projection,
                check_utf8,
            ))
        })
        .collect();
    let mut out: Option<DataFrame> = None;
    for part in parts {
        let df = match part? {
            Ok(df) => df,
            Err(e) => return Some(Err(e)),
        };
        match &mut out {
            None => out = Some(df),
            Some(acc) => {
                if let Err(e) = acc.vstack_mut_owned(df) {
                    return Some(Err(e));
                }
            }
        }
    }
    Some(Ok(match out {
        Some(df) => df,
        None => DataFrame::empty_with_schema(&projected_schema(schema, projection)),
    }))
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
        match body[pos + target..].iter().position(|&b| b == b'\n') {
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
/// sizes, at most a few MiB so a chunk's text and columns stay in cache. Debug builds use
/// tiny chunks so that the tests cross many chunk boundaries.
fn chunk_target(len: usize) -> usize {
    let min = if cfg!(debug_assertions) {
        256
    } else {
        256 << 10
    };
    let per_thread = len.div_ceil(4 * rayon::current_num_threads().max(1));
    per_thread.clamp(min, 4 << 20)
}

/// Number of `\n` in `b`, and whether it holds a `"`; one pass the compiler vectorises.
fn count_newlines_and_quotes(b: &[u8]) -> (usize, bool) {
    const LANES: usize = 32;
    let mut newlines = 0usize;
    let mut quote = 0u8;
    let mut blocks = b.chunks_exact(LANES * 255);
    for big in &mut blocks {
        let mut acc = [0u8; LANES];
        for block in big.chunks_exact(LANES) {
            for i in 0..LANES {
                acc[i] += u8::from(block[i] == b'\n');
                quote |= u8::from(block[i] == b'"');
            }
        }
        newlines += acc.iter().map(|&c| usize::from(c)).sum::<usize>();
    }
    for &c in blocks.remainder() {
        newlines += usize::from(c == b'\n');
        quote |= u8::from(c == b'"');
    }
    (newlines, quote != 0)
}

/// One chunk through polars' parser, with the row-count check of polars' CSV source.
fn parse_chunk(
    chunk: &[u8],
    n_lines: usize,
    parse_options: &CsvParseOptions,
    schema: &Schema,
    projection: &[usize],
    check_utf8: bool,
) -> PolarsResult<DataFrame> {
    if check_utf8 && !validate_utf8(chunk) {
        polars_bail!(ComputeError: "invalid utf-8 sequence");
    }
    let df = read_chunk(
        chunk,
        parse_options,
        schema,
        false,
        projection,
        0,
        n_lines,
        None,
        usize::MAX,
        chunk.len(),
        Some(0),
    )?;
    if df.height() != n_lines {
        polars_bail!(ComputeError: "CSV malformed: expected {} rows, actual {} rows", n_lines, df.height());
    }
    Ok(df)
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
/// direct scan yields one chunk per parsed piece of the file; copying every column into one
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
    /// (chunk, index within the chunk) of row `r`.
    #[inline]
    pub(crate) fn locate(&self, r: usize) -> (usize, usize) {
        let k = self.starts.partition_point(|&s| s <= r).saturating_sub(1);
        (k, r - self.starts[k])
    }
}

/// A scanned column read in place, one slice per chunk (see [`Rows`]).
pub(crate) struct Parts<'a, T>(Vec<&'a [T]>);

impl<T: Copy> Parts<'_, T> {
    #[inline]
    pub(crate) fn at(&self, (k, i): (usize, usize)) -> T {
        self.0[k][i]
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

    /// The direct parser and polars' lazy scan agree (same frame, or both fail) on quote-free
    /// text with many chunk boundaries, a missing final newline, CRLF, ragged and empty rows.
    #[test]
    fn direct_parse_matches_the_lazy_scan() {
        let header = "a,b,skip,c,s\n";
        let mut body = String::new();
        for i in 0..3000 {
            body += &format!("{i},{}.25,zz{i},{},x{}\n", i as f64 * 0.5, -i, i % 7);
        }
        let variants = [
            format!("{header}{body}"),
            format!("{header}{}", body.trim_end()),
            format!("{header}{}", body.replace('\n', "\r\n")),
            format!("{header}{body}5,1.0\n"),
            format!("{header}{body}\n"),
            format!("{header}{body}1,2,3,4,5,6,7\n"),
            format!("{header}1,abc,x,3,y\n"),
            header.to_string(),
        ];
        let schema: Schema = [
            ("a", DataType::Int64),
            ("b", DataType::Float64),
            ("skip", DataType::String),
            ("c", DataType::Int64),
            ("s", DataType::String),
        ]
        .into_iter()
        .map(|(n, t)| Field::new(n.into(), t))
        .collect();
        let names = ["a", "b", "c", "s"];
        let dir = tempfile::tempdir().unwrap();
        for (k, text) in variants.iter().enumerate() {
            let path = dir.path().join(format!("v{k}.csv"));
            std::fs::write(&path, text).unwrap();
            let direct = parse_direct(text.as_bytes(), &schema, &[0, 1, 3, 4])
                .expect("no quotes: direct path")
                .and_then(|df| df.select(names));
            let lazy = scan_lazy(&path, schema.clone())
                .unwrap()
                .select(names.iter().map(|&n| col(n)).collect::<Vec<_>>())
                .collect();
            match (direct, lazy) {
                (Ok(d), Ok(l)) => assert!(d.equals_missing(&l), "variant {k}:\n{d:?}\n{l:?}"),
                (Err(_), Err(_)) => {}
                (d, l) => panic!("variant {k}: direct {d:?}, lazy {l:?}"),
            }
        }
    }

    #[test]
    fn quoted_files_take_the_lazy_scan() {
        let schema: Schema = [Field::new("a".into(), DataType::String)]
            .into_iter()
            .collect();
        assert!(parse_direct(b"a\n\"x\ny\"\n", &schema, &[0]).is_none());
        assert!(parse_direct(b"\"a\"\nx\n", &schema, &[0]).is_none());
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
        assert_eq!(count_newlines_and_quotes(&body), (5000, false));
        let long = vec![b'\n'; 100_000];
        assert_eq!(count_newlines_and_quotes(&long).0, 100_000);
    }
}
