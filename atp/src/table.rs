//! The benches' tables: one set of rows printed as a markdown table (stdout) and written as CSV
//! (`atp bench <family> --out DIR`), so that the two cannot disagree.

/// Column names and rows of cells (already formatted).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Table {
    /// Column names.
    pub columns: Vec<String>,
    /// Rows, each with one cell per column.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these columns and no rows.
    pub fn new(columns: &[&str]) -> Table {
        Table {
            columns: columns.iter().map(|c| c.to_string()).collect(),
            rows: vec![],
        }
    }

    /// Appends a row (missing cells are empty, extra ones dropped).
    pub fn push(&mut self, mut row: Vec<String>) {
        row.resize(self.columns.len(), String::new());
        self.rows.push(row);
    }

    /// GitHub-flavoured markdown: a header row, a rule, the rows (`|` in a cell escaped).
    pub fn markdown(&self) -> String {
        let cell = |c: &str| c.replace('|', "\\|");
        let line = |cells: &[String]| {
            let mut s = String::from("|");
            for c in cells {
                s += &format!(" {} |", cell(c));
            }
            s + "\n"
        };
        let mut out = line(&self.columns);
        out += &line(&vec!["---".to_string(); self.columns.len()]);
        for r in &self.rows {
            out += &line(r);
        }
        out
    }

    /// CSV (RFC 4180): a header line, then the rows; cells with a comma, quote or line break quoted.
    pub fn csv(&self) -> String {
        let cell = |c: &str| {
            if c.contains([',', '"', '\n', '\r']) {
                format!("\"{}\"", c.replace('"', "\"\""))
            } else {
                c.to_string()
            }
        };
        let line =
            |cells: &[String]| cells.iter().map(|c| cell(c)).collect::<Vec<_>>().join(",") + "\n";
        let mut out = line(&self.columns);
        for r in &self.rows {
            out += &line(r);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_table_as_markdown_and_csv() {
        let mut t = Table::new(&["J", "error", "note"]);
        t.push(vec!["4".into(), "1.0e-3".into(), "a, \"b\"".into()]);
        t.push(vec!["all".into(), "2e-4".into()]);
        assert_eq!(
            t.markdown(),
            "| J | error | note |\n| --- | --- | --- |\n| 4 | 1.0e-3 | a, \"b\" |\n| all | 2e-4 |  |\n"
        );
        assert_eq!(
            t.csv(),
            "J,error,note\n4,1.0e-3,\"a, \"\"b\"\"\"\nall,2e-4,\n"
        );
    }
}
