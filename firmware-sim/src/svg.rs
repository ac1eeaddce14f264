//! The workspace's one SVG writer. It draws the firmware's episode pictures ([`crate::render`])
//! and the trainer's charts (learning curves, report figures, the model report).
//!
//! A [`Document`] is written element by element as text, one element per line, so the output
//! is plain, diffable and viewable in any browser. Every caller's text goes through [`escape`],
//! and [`Document::finish`] closes the root, so that a document is well-formed whatever the
//! captions and labels hold. [`element_names`] is the well-formedness check that the tests of both
//! crates apply to what they draw.

use std::fmt::{self, Write as _};

/// Escapes text for XML content and attribute values.
pub fn escape(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `x,y` pairs with two decimals, space-separated: the `points` of a polyline.
pub fn points(xy: impl IntoIterator<Item = (f64, f64)>) -> String {
    let mut out = String::new();
    for (i, (x, y)) in xy.into_iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        let _ = write!(out, "{x:.2},{y:.2}");
    }
    out
}

/// An SVG document being written.
#[derive(Debug, Clone)]
pub struct Document {
    text: String,
}

impl Document {
    /// A document of `width × height` pixels with its own coordinate system, and any extra root
    /// attributes (`extra` is written as it is, after a space, e.g. `font-family="sans-serif"`).
    /// `xml_declaration` puts `<?xml …?>` first, for a file that is opened on its own.
    pub fn new(width: f64, height: f64, extra: &str, xml_declaration: bool) -> Self {
        let mut text = String::new();
        if xml_declaration {
            text.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
        }
        let extra = if extra.is_empty() {
            String::new()
        } else {
            format!(" {extra}")
        };
        let _ = writeln!(
            text,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" viewBox="0 0 {width} {height}"{extra}>"#
        );
        Self { text }
    }

    /// Writes one element (or a group on one line), then a line break. Text inside it must come
    /// from [`escape`].
    pub fn line(&mut self, element: fmt::Arguments<'_>) {
        let _ = self.text.write_fmt(element);
        self.text.push('\n');
    }

    /// Closes the root element and returns the document.
    pub fn finish(mut self) -> String {
        self.text.push_str("</svg>\n");
        self.text
    }
}

/// Checks that `doc` is well-formed as this writer produces it, and returns its element names in
/// document order: every `<name …>` is closed by `</name>` in nesting order or self-closed,
/// attribute quotes are balanced, text holds no stray `>` and no `&` that is not one of the
/// escapes of [`escape`], and there is exactly one root element. The error names the first
/// problem.
pub fn element_names(doc: &str) -> Result<Vec<String>, String> {
    let mut stack: Vec<String> = Vec::new();
    let mut names = Vec::new();
    let mut roots = 0;
    let mut rest = doc;
    while let Some(open) = rest.find('<') {
        let text = &rest[..open];
        if text.contains('>') {
            return Err(format!("stray '>' in text {text:?}"));
        }
        if !stack.is_empty() {
            for (k, _) in text.match_indices('&') {
                let entity = &text[k..];
                if !["&amp;", "&lt;", "&gt;", "&quot;"]
                    .iter()
                    .any(|e| entity.starts_with(e))
                {
                    return Err(format!("bare & in {text:?}"));
                }
            }
        }
        let close = rest[open..]
            .find('>')
            .ok_or_else(|| "unterminated tag".to_string())?
            + open;
        let tag = &rest[open + 1..close];
        if tag.matches('"').count() % 2 != 0 {
            return Err(format!("unbalanced quotes in <{tag}>"));
        }
        if tag.contains('<') {
            return Err(format!("'<' inside tag <{tag}>"));
        }
        if tag.starts_with('?') {
            if !tag.ends_with('?') {
                return Err(format!("processing instruction <{tag}>"));
            }
        } else if let Some(name) = tag.strip_prefix('/') {
            let top = stack
                .pop()
                .ok_or_else(|| format!("</{name}> without an opening tag"))?;
            if top != name.trim() {
                return Err(format!("</{name}> closes <{top}>"));
            }
        } else {
            let name: String = tag
                .chars()
                .take_while(|c| !c.is_whitespace() && *c != '/')
                .collect();
            if name.is_empty() {
                return Err("empty tag name".into());
            }
            if stack.is_empty() {
                roots += 1;
            }
            names.push(name.clone());
            if !tag.ends_with('/') {
                stack.push(name);
            }
        }
        rest = &rest[close + 1..];
    }
    if !stack.is_empty() {
        return Err(format!("unclosed {stack:?}"));
    }
    if roots != 1 {
        return Err(format!("{roots} root elements, not one"));
    }
    Ok(names)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_document_with_hostile_text_is_well_formed() {
        let mut d = Document::new(100.0, 50.0, r#"font-size="12""#, true);
        d.line(format_args!(
            r#"<text x="1" y="2">{}</text>"#,
            escape(r#"a < b & "c" > d"#)
        ));
        d.line(format_args!(
            r#"<polyline points="{}" fill="none"/>"#,
            points([(0.0, 1.0), (2.5, 3.25)])
        ));
        let doc = d.finish();
        assert_eq!(
            element_names(&doc),
            Ok(vec!["svg".into(), "text".into(), "polyline".into()])
        );
        assert!(doc.contains("a &lt; b &amp; &quot;c&quot; &gt; d"));
        assert!(doc.contains(r#"points="0.00,1.00 2.50,3.25""#));
        assert!(doc.starts_with("<?xml") && doc.ends_with("</svg>\n"));
    }

    #[test]
    fn the_checker_rejects_broken_documents() {
        for broken in [
            "<svg><g></svg></g>",
            "<svg>",
            "<svg a=\"1></svg>",
            "<a/><b/>",
            "<svg>fish & chips</svg>",
            "<svg><text>1 > 2</text></svg>",
        ] {
            assert!(element_names(broken).is_err(), "{broken}");
        }
        assert!(element_names("<svg><g/><text>&amp;</text></svg>").is_ok());
    }
}
