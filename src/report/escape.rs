//! Escaping text for the report's HTML, shared by the page ([`super::html`])
//! and its sections ([`super::designed`]).

/// Escapes text for HTML.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}
