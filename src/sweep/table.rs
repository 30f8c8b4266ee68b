//! A sweep's results as a table: one column set, written as CSV and as
//! Parquet (the `parquet` crate's column writer, no Arrow), in point order.

use std::sync::Arc;

use parquet::basic::{LogicalType, Repetition, Type as PhysicalType};
use parquet::data_type::{BoolType, ByteArray, ByteArrayType, DoubleType, Int64Type};
use parquet::file::properties::WriterProperties;
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::Type;

use super::point::PointResult;

/// One column's values.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    /// Whole numbers, never missing.
    Int(Vec<i64>),
    /// Floats, `None` where the point has none.
    Float(Vec<Option<f64>>),
    /// Booleans, `None` where the point has none.
    Bool(Vec<Option<bool>>),
    /// Text, never missing (empty where nothing applies).
    Text(Vec<String>),
}

/// The table: column names (units in the names) and their values.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// `(name, values)`, in order.
    pub columns: Vec<(String, Column)>,
}

impl Table {
    /// The table of `rows` (sorted by index by the caller) for a sweep with
    /// `axis_paths`: `index`, one column per axis, then the result columns.
    pub fn new(axis_paths: &[&str], rows: &[PointResult]) -> Table {
        let f = |g: fn(&PointResult) -> Option<f64>| Column::Float(rows.iter().map(g).collect());
        let b = |g: fn(&PointResult) -> Option<bool>| Column::Bool(rows.iter().map(g).collect());
        let mut columns = vec![(
            "index".to_string(),
            Column::Int(rows.iter().map(|r| r.index as i64).collect()),
        )];
        for (j, path) in axis_paths.iter().enumerate() {
            columns.push((
                path.to_string(),
                Column::Float(rows.iter().map(|r| r.params.get(j).copied()).collect()),
            ));
        }
        columns.extend([
            (
                "status".into(),
                Column::Text(rows.iter().map(|r| r.status.name().to_string()).collect()),
            ),
            ("feasible".into(), b(|r| Some(r.feasible))),
            ("cost".into(), f(|r| r.cost)),
            ("passed".into(), b(|r| r.passed)),
            ("reached".into(), b(|r| r.reached)),
            ("final_position_error_m".into(), f(|r| r.final_position_error_m)),
            ("final_angle_error_deg".into(), f(|r| r.final_angle_error_deg)),
            (
                "modes".into(),
                Column::Text(rows.iter().map(|r| r.modes.clone()).collect()),
            ),
            (
                "failure".into(),
                Column::Text(rows.iter().map(|r| r.failure.clone()).collect()),
            ),
            ("furthest_time_s".into(), f(|r| r.furthest_time_s)),
            ("plan_time_s".into(), f(|r| Some(r.plan_time_s))),
            ("verify_time_s".into(), f(|r| Some(r.verify_time_s))),
        ]);
        Table { columns }
    }

    fn rows(&self) -> usize {
        self.columns.first().map_or(0, |(_, c)| match c {
            Column::Int(v) => v.len(),
            Column::Float(v) => v.len(),
            Column::Bool(v) => v.len(),
            Column::Text(v) => v.len(),
        })
    }

    /// CSV (RFC 4180 quoting; floats in Rust's shortest round-trip form;
    /// missing values empty).
    pub fn to_csv(&self) -> String {
        let quote = |s: &str| {
            if s.contains([',', '"', '\n', '\r']) {
                format!("\"{}\"", s.replace('"', "\"\""))
            } else {
                s.to_string()
            }
        };
        let mut out = self.columns.iter().map(|(n, _)| quote(n)).collect::<Vec<_>>().join(",");
        out.push('\n');
        for i in 0..self.rows() {
            let cells: Vec<String> = self
                .columns
                .iter()
                .map(|(_, c)| match c {
                    Column::Int(v) => v[i].to_string(),
                    Column::Float(v) => v[i].map(|x| x.to_string()).unwrap_or_default(),
                    Column::Bool(v) => v[i].map(|x| x.to_string()).unwrap_or_default(),
                    Column::Text(v) => quote(&v[i]),
                })
                .collect();
            out.push_str(&cells.join(","));
            out.push('\n');
        }
        out
    }

    /// The Parquet schema: `index` INT64, floats DOUBLE (optional), booleans
    /// BOOLEAN (optional), text BYTE_ARRAY as UTF-8 strings.
    fn parquet_schema(&self) -> parquet::errors::Result<Type> {
        let fields = self
            .columns
            .iter()
            .map(|(name, c)| {
                let (physical, repetition, logical) = match c {
                    Column::Int(_) => (PhysicalType::INT64, Repetition::REQUIRED, None),
                    Column::Float(_) => (PhysicalType::DOUBLE, Repetition::OPTIONAL, None),
                    Column::Bool(_) => (PhysicalType::BOOLEAN, Repetition::OPTIONAL, None),
                    Column::Text(_) => (
                        PhysicalType::BYTE_ARRAY,
                        Repetition::REQUIRED,
                        Some(LogicalType::String),
                    ),
                };
                Type::primitive_type_builder(name, physical)
                    .with_repetition(repetition)
                    .with_logical_type(logical)
                    .build()
                    .map(Arc::new)
            })
            .collect::<parquet::errors::Result<Vec<_>>>()?;
        Type::group_type_builder("sweep").with_fields(fields).build()
    }

    /// The table as a Parquet file (one row group, uncompressed).
    pub fn to_parquet(&self) -> parquet::errors::Result<Vec<u8>> {
        let schema = Arc::new(self.parquet_schema()?);
        let props = Arc::new(
            WriterProperties::builder()
                .set_created_by("wholearm sweep".into())
                .build(),
        );
        let mut bytes = Vec::new();
        let mut writer = SerializedFileWriter::new(&mut bytes, schema, props)?;
        let mut group = writer.next_row_group()?;
        for (_, column) in &self.columns {
            let mut col = group.next_column()?.expect("one writer per schema column");
            match column {
                Column::Int(v) => {
                    col.typed::<Int64Type>().write_batch(v, None, None)?;
                }
                Column::Float(v) => {
                    let (values, levels) = present(v);
                    col.typed::<DoubleType>().write_batch(&values, Some(&levels), None)?;
                }
                Column::Bool(v) => {
                    let (values, levels) = present(v);
                    col.typed::<BoolType>().write_batch(&values, Some(&levels), None)?;
                }
                Column::Text(v) => {
                    let values: Vec<ByteArray> = v.iter().map(|s| ByteArray::from(s.as_str())).collect();
                    col.typed::<ByteArrayType>().write_batch(&values, None, None)?;
                }
            }
            col.close()?;
        }
        group.close()?;
        writer.close()?;
        Ok(bytes)
    }
}

/// The present values of an optional column and its definition levels
/// (1 present, 0 missing).
fn present<T: Copy>(v: &[Option<T>]) -> (Vec<T>, Vec<i16>) {
    (
        v.iter().flatten().copied().collect(),
        v.iter().map(|x| i16::from(x.is_some())).collect(),
    )
}
