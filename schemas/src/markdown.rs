//! Markdown tables, for every report that writes one (evaluation summaries, the results
//! page, the audit, the configuration reference): one header, one `|---|` rule, rows
//! of cells; a `|` inside a cell is escaped.

/// A Markdown table built row by row.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MarkdownTable {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl MarkdownTable {
    /// A table with these column headings.
    pub fn new<S: Into<String>>(header: impl IntoIterator<Item = S>) -> Self {
        Self {
            header: header.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// Adds a row; it must have one cell per column.
    pub fn row<S: Into<String>>(&mut self, cells: impl IntoIterator<Item = S>) -> &mut Self {
        let cells: Vec<String> = cells.into_iter().map(Into::into).collect();
        assert_eq!(
            cells.len(),
            self.header.len(),
            "a row of {} cells in a table of {} columns ({:?})",
            cells.len(),
            self.header.len(),
            self.header
        );
        self.rows.push(cells);
        self
    }

    /// How many rows it has.
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Whether it has no rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The table, each line ending in a newline.
    pub fn render(&self) -> String {
        let line = |cells: &[String]| {
            let escaped: Vec<String> = cells.iter().map(|c| c.replace('|', "\\|")).collect();
            format!("| {} |\n", escaped.join(" | "))
        };
        let mut out = line(&self.header);
        out.push('|');
        out.push_str(&"---|".repeat(self.header.len()));
        out.push('\n');
        for row in &self.rows {
            out.push_str(&line(row));
        }
        out
    }
}

impl std::fmt::Display for MarkdownTable {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.render())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_table_renders_header_rule_and_rows_with_pipes_escaped() {
        let mut t = MarkdownTable::new(["k", "rate"]);
        t.row(["2", "0.5"]).row(["a|b", ""]);
        assert_eq!(
            t.render(),
            "| k | rate |\n|---|---|\n| 2 | 0.5 |\n| a\\|b |  |\n"
        );
        assert_eq!(t.len(), 2);
    }

    #[test]
    #[should_panic(expected = "a row of 1 cells in a table of 2 columns")]
    fn a_row_of_the_wrong_width_is_refused() {
        MarkdownTable::new(["k", "rate"]).row(["2"]);
    }
}
