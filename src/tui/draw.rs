//! Drawing a [`CaptureView`]: the whole capture screen, from the view alone.
//!
//! Layout (80x24 and up): a title line with the progress bar; an optional re-basing banner;
//! the body in two columns: on the left the current entry and, for markers, a side view of
//! the horse (head to the left) or, for tape, the list of measurements; on the right the
//! source, the report and the protocol rows around the current one; at the bottom the status
//! line and the key hints. Narrower terminals drop the diagram and stack the panels; below
//! 40x10 only a "terminal too small" line is drawn. With `no_color` nothing is coloured:
//! the diagram's kinds differ by symbol and the rest by modifiers.

use ratatui::Frame;
use ratatui::buffer::Buffer;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Points};
use ratatui::widgets::{Block, Borders, Clear, Padding, Paragraph, Wrap};

use super::view::{CaptureView, DiagramPoint, DiagramSide, Mode, PointKind, Row, RowState};

/// Below this the screen is replaced by a "terminal too small" line.
const MIN_WIDTH: u16 = 40;
/// Below this the screen is replaced by a "terminal too small" line.
const MIN_HEIGHT: u16 = 10;
/// From this width on the body has two columns and the diagram.
const TWO_COLUMNS: u16 = 72;

/// Symbols of the diagram (the same with and without colour).
const SYM_TAKEN: &str = "•";
const SYM_FLAGGED: &str = "!";
const SYM_CURRENT: &str = "◆";

/// Styles, with or without colour.
#[derive(Clone, Copy)]
struct Theme {
    color: bool,
}

impl Theme {
    fn fg(self, c: Color) -> Style {
        if self.color {
            Style::new().fg(c)
        } else {
            Style::new()
        }
    }
    fn bold(self) -> Style {
        Style::new().add_modifier(Modifier::BOLD)
    }
    fn faint(self) -> Style {
        if self.color {
            Style::new().fg(Color::DarkGray)
        } else {
            Style::new().add_modifier(Modifier::DIM)
        }
    }
    fn border(self) -> Style {
        self.faint()
    }
    fn current(self) -> Style {
        self.fg(Color::Yellow).add_modifier(Modifier::BOLD)
    }
    fn flagged(self) -> Style {
        self.fg(Color::Red).add_modifier(Modifier::BOLD)
    }
    fn good(self) -> Style {
        self.fg(Color::Green).add_modifier(Modifier::BOLD)
    }
    fn busy(self) -> Style {
        self.fg(Color::Cyan).add_modifier(Modifier::BOLD)
    }
    fn key(self) -> Style {
        self.fg(Color::Cyan).add_modifier(Modifier::BOLD)
    }
    /// Warnings and the disconnected arm: white on red, or reverse video.
    fn alarm(self) -> Style {
        if self.color {
            Style::new()
                .fg(Color::White)
                .bg(Color::Red)
                .add_modifier(Modifier::BOLD)
        } else {
            Style::new().add_modifier(Modifier::BOLD | Modifier::REVERSED)
        }
    }
    /// The re-basing banner: black on yellow, or reverse video.
    fn banner(self) -> Style {
        if self.color {
            Style::new()
                .fg(Color::Black)
                .bg(Color::Yellow)
                .add_modifier(Modifier::BOLD)
        } else {
            Style::new().add_modifier(Modifier::BOLD | Modifier::REVERSED)
        }
    }
    /// The selected row of a list.
    fn selected(self) -> Style {
        Style::new().add_modifier(Modifier::REVERSED | Modifier::BOLD)
    }
    fn canvas(self, c: Color) -> Color {
        if self.color { c } else { Color::Reset }
    }
}

/// Draws `view` into the whole frame.
pub fn draw(frame: &mut Frame, view: &CaptureView) {
    let area = frame.area();
    let th = Theme {
        color: !view.no_color,
    };
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        let msg = format!(
            "terminal too small ({}x{}); need at least 40x10 (80x24 shows everything)",
            area.width, area.height
        );
        frame.render_widget(
            Paragraph::new(msg)
                .style(th.bold())
                .wrap(Wrap { trim: true }),
            area,
        );
        return;
    }
    let w = usize::from(area.width);

    let end_banner = view
        .end
        .as_ref()
        .filter(|_| view.rebase.is_none())
        .map(|e| {
            let mut head = format!("DONE: {} of {} taken", e.taken, e.total);
            if !e.skipped.is_empty() {
                head.push_str(&format!(", skipped: {}", e.skipped.join(", ")));
            }
            head.push_str(if e.written {
                " · outputs written · ↑↓ go back to one · w write again · q quit"
            } else {
                " · writing the outputs… · ↑↓ go back to one"
            });
            let mut v = wrap(&head, w.saturating_sub(2));
            v.truncate(3);
            v.into_iter().map(|l| format!(" {l}")).collect::<Vec<_>>()
        });
    let banner = view.rebase.map(|(n, rms)| {
        let head = "RE-BASING: touch markers already captured, from the new base";
        let mut tail = format!("{n} touched (3 needed)");
        if let Some(r) = rms {
            tail.push_str(&format!(", r.m.s. {r:.1} mm"));
        }
        let one = format!(" {head} — {tail} ");
        if one.chars().count() <= w {
            vec![one]
        } else {
            let mut v = wrap(head, w.saturating_sub(2));
            v.push(tail);
            v.into_iter().map(|l| format!(" {l}")).collect()
        }
    });
    let banner = banner.or(end_banner);
    let banner_h = banner.as_ref().map_or(0, Vec::len);
    let check_lines = view.check.as_ref().map_or(Vec::new(), |c| {
        let mut v = wrap(c, w.saturating_sub(2));
        v.truncate(2);
        v
    });
    let status_lines = if view.status.is_empty() {
        vec![String::new()]
    } else {
        let mut v = wrap(&view.status, w.saturating_sub(2));
        v.truncate(2);
        v
    };

    let [title_a, banner_a, body_a, check_a, status_a, keys_a] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(len_u16(banner_h)),
        Constraint::Min(0),
        Constraint::Length(len_u16(check_lines.len())),
        Constraint::Length(len_u16(status_lines.len())),
        Constraint::Length(1),
    ])
    .areas(area);

    draw_title(frame, title_a, view, th);
    if let Some(lines) = banner {
        let lines: Vec<Line> = lines.into_iter().map(Line::from).collect();
        frame.render_widget(Paragraph::new(lines).style(th.banner()), banner_a);
    }
    if area.width >= TWO_COLUMNS {
        draw_two_columns(frame, body_a, view, th);
    } else {
        draw_one_column(frame, body_a, view, th);
    }
    if !check_lines.is_empty() {
        let lines: Vec<Line> = check_lines
            .into_iter()
            .map(|l| Line::from(Span::styled(format!(" {l}"), th.flagged())))
            .collect();
        frame.render_widget(Paragraph::new(lines), check_a);
    }
    let status_style = if view.status_is_warning {
        th.alarm()
    } else {
        Style::new()
    };
    let lines: Vec<Line> = status_lines
        .into_iter()
        .map(|l| Line::from(format!(" {l}")))
        .collect();
    frame.render_widget(Paragraph::new(lines).style(status_style), status_a);
    draw_keys(frame, keys_a, view, th);

    if view.help {
        draw_help(frame, area, view, th);
    }
}

/// `n` as a `u16`, saturating.
fn len_u16(n: usize) -> u16 {
    u16::try_from(n).unwrap_or(u16::MAX)
}

/// The title line: name, mode, `taken/total` and a bar.
fn draw_title(frame: &mut Frame, area: Rect, view: &CaptureView, th: Theme) {
    let total = view.rows.len();
    let taken = view.taken();
    let mode = match view.mode {
        Mode::Markers => "markers",
        Mode::Tape => "tape",
    };
    let count = format!("{taken}/{total}");
    let pct = (taken * 100 + total / 2).checked_div(total).unwrap_or(0);
    let pct = format!(" {pct:>3}%");
    let mut spans = vec![
        Span::styled(" canter capture", th.bold()),
        Span::styled(" │ ", th.faint()),
        Span::raw(mode),
        Span::styled(" │ ", th.faint()),
        Span::styled(count, th.bold()),
        Span::raw(" "),
    ];
    let used: usize = spans.iter().map(Span::width).sum();
    let room = usize::from(area.width).saturating_sub(used + pct.len() + 1);
    let bar_w = room.min(50);
    if bar_w >= 5 {
        let filled = (taken * bar_w + total / 2)
            .checked_div(total)
            .unwrap_or(0)
            .min(bar_w);
        spans.push(Span::styled("█".repeat(filled), th.good()));
        spans.push(Span::styled("░".repeat(bar_w - filled), th.faint()));
        spans.push(Span::raw(pct));
    }
    frame.render_widget(Paragraph::new(Line::from(spans)), area);
}

/// The body from 72 columns on: entry and diagram (or tape list) left, panels right.
fn draw_two_columns(frame: &mut Frame, area: Rect, view: &CaptureView, th: Theme) {
    let right_w = (area.width * 2 / 5).clamp(36, 56);
    let [left, right] = Layout::horizontal([Constraint::Min(0), Constraint::Length(right_w)])
        .spacing(1)
        .areas(area);

    // Left: the current entry, then the diagram or the tape list.
    let entry = entry_lines(view, th, usize::from(left.width));
    let entry_h = len_u16(entry.len() + 1).min(left.height / 2);
    let [entry_a, main_a] =
        Layout::vertical([Constraint::Length(entry_h), Constraint::Min(0)]).areas(left);
    section(frame, entry_a, entry_title(view), entry, th);
    match view.mode {
        Mode::Markers => draw_diagram(frame, main_a, view, th),
        Mode::Tape => draw_tape_list(frame, main_a, view, th),
    }

    // Right: source, report, and (markers) the rows around the current one.
    let inner_w = usize::from(right.width);
    let source = source_lines(view, th, inner_w);
    let source_h = len_u16(source.len() + 1);
    let list_min: u16 = if view.mode == Mode::Markers { 4 } else { 0 };
    let report_room = right.height.saturating_sub(source_h + list_min);
    let report = report_lines(
        view,
        th,
        inner_w,
        usize::from(report_room.saturating_sub(1)),
    );
    let report_h = len_u16(report.len() + 1).min(report_room);
    let [source_a, report_a, list_a] = Layout::vertical([
        Constraint::Length(source_h),
        Constraint::Length(report_h),
        Constraint::Min(0),
    ])
    .areas(right);
    section(frame, source_a, Line::from(" Source "), source, th);
    section(frame, report_a, Line::from(" Report "), report, th);
    if view.mode == Mode::Markers {
        draw_rows(frame, list_a, view, th, false);
    }
}

/// The body below 72 columns: entry, source, report and rows stacked, no diagram.
fn draw_one_column(frame: &mut Frame, area: Rect, view: &CaptureView, th: Theme) {
    let w = usize::from(area.width);
    let entry = entry_lines(view, th, w);
    let source = source_lines(view, th, w);
    let entry_h = len_u16(entry.len() + 1).min(area.height / 3);
    let source_h = len_u16(source.len() + 1);
    let report_room = area
        .height
        .saturating_sub(entry_h + source_h)
        .saturating_sub(3);
    let report = report_lines(view, th, w, usize::from(report_room.saturating_sub(1)));
    let report_h = len_u16(report.len() + 1).min(report_room);
    let [entry_a, source_a, report_a, list_a] = Layout::vertical([
        Constraint::Length(entry_h),
        Constraint::Length(source_h),
        Constraint::Length(report_h),
        Constraint::Min(0),
    ])
    .areas(area);
    section(frame, entry_a, entry_title(view), entry, th);
    section(frame, source_a, Line::from(" Source "), source, th);
    section(frame, report_a, Line::from(" Report "), report, th);
    draw_rows(frame, list_a, view, th, view.mode == Mode::Tape);
}

/// A titled section: a top rule with the title, then `lines`.
fn section(frame: &mut Frame, area: Rect, title: Line<'static>, lines: Vec<Line>, th: Theme) {
    let block = Block::new()
        .borders(Borders::TOP)
        .border_style(th.border())
        .title(title.style(th.bold()));
    let inner = block.inner(area);
    frame.render_widget(block, area);
    frame.render_widget(Paragraph::new(lines), inner);
}

/// The current entry's section title: "Marker 40 of 89".
fn entry_title(view: &CaptureView) -> Line<'static> {
    let what = match view.mode {
        Mode::Markers => "Marker",
        Mode::Tape => "Measurement",
    };
    if view.current < view.rows.len() {
        Line::from(format!(
            " {what} {} of {} ",
            view.current + 1,
            view.rows.len()
        ))
    } else {
        Line::from(format!(" All {} done ", view.rows.len()))
    }
}

/// The current entry: id (bold) and where it stands, description, role.
fn entry_lines(view: &CaptureView, th: Theme, w: usize) -> Vec<Line<'static>> {
    let mut out = Vec::new();
    if let Some(row) = view.rows.get(view.current) {
        let mut spans = vec![Span::styled(truncate(&row.id, w), th.current())];
        let was = row
            .value
            .as_ref()
            .map(|v| format!("was {v}; type again to replace it"));
        let note = match (row.flagged, row.state, was) {
            (true, _, Some(was)) => Some((format!("flagged, {was}"), th.flagged())),
            (true, _, None) => Some(("flagged: retake?".to_string(), th.flagged())),
            (false, RowState::Taken, Some(was)) => Some((was, th.faint())),
            (false, RowState::Taken, None) if view.keys.rebasing => Some((
                "taken: touch it again from the new base".to_string(),
                th.faint(),
            )),
            (false, RowState::Taken, None) => {
                Some(("taken: capturing again replaces it".to_string(), th.faint()))
            }
            (false, RowState::Skipped, _) => Some(("skipped".to_string(), th.faint())),
            (false, RowState::Todo, _) => None,
        };
        match note {
            Some((note, style)) if row.id.chars().count() + 2 + note.chars().count() <= w => {
                spans.push(Span::raw("  "));
                spans.push(Span::styled(note, style));
                out.push(Line::from(spans));
            }
            // Too long beside the id: on a line of its own.
            Some((note, style)) => {
                out.push(Line::from(spans));
                out.push(Line::from(Span::styled(truncate(&note, w), style)));
            }
            None => out.push(Line::from(spans)),
        }
    }
    for l in wrap(&view.description, w) {
        if !l.is_empty() {
            out.push(Line::from(l));
        }
    }
    if !view.role.is_empty() {
        for l in wrap(&view.role, w) {
            out.push(Line::from(Span::styled(l, th.faint())));
        }
    }
    out
}

/// The source: name, live tip and pedal (or DISCONNECTED), typed input, last distance.
fn source_lines(view: &CaptureView, th: Theme, w: usize) -> Vec<Line<'static>> {
    let s = &view.source;
    let mut out = vec![Line::from(Span::styled(truncate(&s.name, w), th.bold()))];
    if let Some(msg) = &s.disconnected {
        for l in wrap(&format!("DISCONNECTED: {msg}"), w.saturating_sub(2)) {
            out.push(Line::from(Span::styled(format!(" {l} "), th.alarm())));
        }
        out.push(Line::from(Span::styled("capture paused", th.flagged())));
    } else if let Some([x, y, z]) = s.tip_mm {
        out.push(Line::from(vec![
            Span::styled("tip ", th.faint()),
            Span::raw(truncate(
                &format!("{x:.1} {y:.1} {z:.1} mm"),
                w.saturating_sub(4),
            )),
        ]));
        out.push(if s.pedal {
            Line::from(vec![
                Span::styled("pedal ", th.faint()),
                Span::styled("DOWN", th.good()),
            ])
        } else {
            Line::from(vec![Span::styled("pedal ", th.faint()), Span::raw("up")])
        });
    }
    if let Some(input) = &s.input {
        // Keep the end of the input (where the cursor is) in view.
        let room = w.saturating_sub(3);
        let n = input.chars().count();
        let shown: String = input.chars().skip(n.saturating_sub(room)).collect();
        out.push(Line::from(vec![
            Span::styled("> ", th.key()),
            Span::styled(shown, th.bold()),
            Span::styled("█", th.bold()),
        ]));
    }
    if let Some(d) = view.last_distance_cm {
        out.push(Line::from(truncate(
            &format!("last point {d:.1} cm from the fit"),
            w,
        )));
    }
    out
}

/// The report: busy, r.m.s., estimated and last morph, then the flagged ids with reasons;
/// at most `max` lines (flagged ids past that are counted).
fn report_lines(view: &CaptureView, th: Theme, w: usize, max: usize) -> Vec<Line<'static>> {
    let r = &view.report;
    let mut out = Vec::new();
    if let Some(busy) = &r.busy {
        out.push(Line::from(Span::styled(
            truncate(&format!("⟳ {busy}…"), w),
            th.busy(),
        )));
    }
    match (r.rms_mm, r.rms_pct) {
        (Some(mm), Some(pct)) => {
            for l in wrap(&format!("r.m.s. {mm:.1} mm, {pct:.2} % of body length"), w) {
                out.push(Line::from(l));
            }
        }
        (Some(mm), None) => out.push(Line::from(format!("r.m.s. {mm:.1} mm"))),
        _ => {
            let why = r.no_fit.clone().unwrap_or_else(|| {
                match view.mode {
                    Mode::Markers => "no fit yet",
                    Mode::Tape => "no report yet",
                }
                .to_string()
            });
            for l in wrap(&why, w) {
                out.push(Line::from(Span::styled(l, th.faint())));
            }
        }
    }
    let mut facts = Vec::new();
    if r.estimated > 0 {
        facts.push(format!("{} estimated", r.estimated));
    }
    if let Some(ms) = r.last_ms {
        facts.push(format!("last morph {ms:.0} ms"));
    }
    if !facts.is_empty() {
        for l in wrap(&facts.join(" · "), w) {
            out.push(Line::from(l));
        }
    }
    if r.flagged.is_empty() {
        out.truncate(max);
        return out;
    }
    let entries: Vec<Vec<Line<'static>>> = r
        .flagged
        .iter()
        .map(|(id, reason)| flagged_entry(id, reason, w, th))
        .collect();
    let room = max.saturating_sub(out.len());
    let total: usize = entries.iter().map(Vec::len).sum();
    let n = r.flagged.len();
    if total < room {
        out.push(Line::from(Span::styled(
            format!("{n} flagged:"),
            th.flagged(),
        )));
        out.extend(entries.into_iter().flatten());
    } else if room >= 3 {
        // The header, whole entries while they fit, and a line counting the rest.
        out.push(Line::from(Span::styled(
            format!("{n} flagged:"),
            th.flagged(),
        )));
        let mut left = room - 2;
        let mut shown = 0;
        for e in entries {
            if e.len() > left {
                break;
            }
            left -= e.len();
            shown += 1;
            out.extend(e);
        }
        out.push(Line::from(Span::styled(
            format!("  … {} more", n - shown),
            th.flagged(),
        )));
    } else if room > 0 {
        let ids: Vec<&str> = r.flagged.iter().map(|(id, _)| id.as_str()).collect();
        out.push(Line::from(Span::styled(
            truncate(&format!("{n} flagged: {}", ids.join(", ")), w),
            th.flagged(),
        )));
    }
    out.truncate(max);
    out
}

/// One flagged id with its reason: "! id: reason", at most two lines.
fn flagged_entry(id: &str, reason: &str, w: usize, th: Theme) -> Vec<Line<'static>> {
    let mut lines = wrap(&format!("{id}: {reason}"), w.saturating_sub(2));
    if lines.len() > 2 {
        lines.truncate(2);
        if let Some(last) = lines.last_mut() {
            *last = truncate(&format!("{last} …"), w.saturating_sub(2));
        }
    }
    lines
        .into_iter()
        .enumerate()
        .map(|(k, l)| {
            if k == 0 {
                match l.strip_prefix(id) {
                    Some(rest) => Line::from(vec![
                        Span::styled("! ", th.flagged()),
                        Span::styled(id.to_string(), th.flagged()),
                        Span::raw(rest.to_string()),
                    ]),
                    None => Line::from(vec![Span::styled("! ", th.flagged()), Span::raw(l)]),
                }
            } else {
                Line::from(format!("  {l}"))
            }
        })
        .collect()
}

/// The glyph of a row: ✓ taken, · todo, – skipped, ! flagged.
fn glyph(row: &Row) -> &'static str {
    if row.flagged {
        "!"
    } else {
        match row.state {
            RowState::Taken => "✓",
            RowState::Todo => "·",
            RowState::Skipped => "–",
        }
    }
}

/// The rows around the current one with their glyphs; `detail` adds the tape's instrument.
fn draw_rows(frame: &mut Frame, area: Rect, view: &CaptureView, th: Theme, detail: bool) {
    if area.height < 2 {
        return;
    }
    let skipped = view
        .rows
        .iter()
        .filter(|r| r.state == RowState::Skipped)
        .count();
    let flagged = view.rows.iter().filter(|r| r.flagged).count();
    let mut title = String::from(" Protocol ");
    if skipped > 0 {
        title.push_str(&format!("· {skipped} skipped "));
    }
    if flagged > 0 {
        title.push_str(&format!("· {flagged} flagged "));
    }
    if let Some(kg) = view.weight_kg.filter(|_| detail) {
        title.push_str(&format!("· weight ≈ {kg:.0} kg "));
    }
    let block = Block::new()
        .borders(Borders::TOP)
        .border_style(th.border())
        .title(Line::from(title).style(th.bold()));
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let n = usize::from(inner.height);
    let w = usize::from(inner.width);
    let len = view.rows.len();
    let start = view
        .current
        .min(len)
        .saturating_sub(n / 2)
        .min(len.saturating_sub(n));
    let tape = crate::protocol::tape();
    let id_w = view
        .rows
        .iter()
        .skip(start)
        .take(n)
        .map(|r| r.id.chars().count())
        .max()
        .unwrap_or(0);
    let value_w = view
        .rows
        .iter()
        .skip(start)
        .take(n)
        .filter_map(|r| r.value.as_ref().map(|v| v.chars().count()))
        .max()
        .unwrap_or(0);
    let mut lines = Vec::new();
    for (i, row) in view.rows.iter().enumerate().skip(start).take(n) {
        let here = i == view.current;
        let mut text = format!("{} {:>2} {}", glyph(row), i + 1, row.id);
        if detail && let Some(t) = tape.iter().find(|t| t.id == row.id) {
            let pad = (id_w + 6).saturating_sub(text.chars().count());
            text.push_str(&" ".repeat(pad));
            text.push_str(&format!("{:8}", t.instrument));
            if let Some(v) = &row.value {
                text.push_str(&format!(" {v:>value_w$}"));
            }
        }
        let text = truncate(&format!("{}{text}", if here { "▶" } else { " " }), w);
        let style = if here {
            th.selected()
        } else if row.flagged {
            th.flagged()
        } else {
            match row.state {
                RowState::Taken => Style::new(),
                RowState::Todo | RowState::Skipped => th.faint(),
            }
        };
        let text = if here { format!("{text:<w$}") } else { text };
        lines.push(Line::from(Span::styled(text, style)));
    }
    frame.render_widget(Paragraph::new(lines), inner);
}

/// Tape mode's main panel: the measurements with their instruments.
fn draw_tape_list(frame: &mut Frame, area: Rect, view: &CaptureView, th: Theme) {
    draw_rows(frame, area, view, th, true);
}

/// The side view of the horse: z horizontal with the head to the left, y up, at the
/// terminal's aspect (a cell about twice as tall as wide). Points still to do are faint
/// braille dots; consecutive points (the protocol's order runs along the head, the spine and
/// down each limb) closer than 30 cm are joined by faint lines so the stick figure reads as
/// a horse; taken, flagged and current points are symbols on top.
fn draw_diagram(frame: &mut Frame, area: Rect, view: &CaptureView, th: Theme) {
    let points: &[DiagramPoint] = &view.diagram;
    let side = view.diagram_side;
    // The legend on the right of the title, as much of it as fits.
    let title = match side {
        DiagramSide::Left => " Left side, head left ",
        DiagramSide::Right => " Right side, head right ",
    };
    // Across the diagram: the head on the left seen from the left, on the right from the
    // right.
    let across = |p: &DiagramPoint| match side {
        DiagramSide::Left => -p.z,
        DiagramSide::Right => p.z,
    };
    // Far-side points are faint dots unless they are the current or a flagged one.
    let symbol =
        |p: &DiagramPoint| p.kind == PointKind::Current || p.kind == PointKind::Flagged || !p.far;
    let mut legend = vec![
        Span::styled(SYM_CURRENT, th.current()),
        Span::raw(" now "),
        Span::styled(SYM_FLAGGED, th.flagged()),
        Span::raw(" flagged "),
    ];
    let room = usize::from(area.width).saturating_sub(title.chars().count() + 2);
    if room >= Line::from(legend.clone()).width() + " • taken".len() {
        legend.splice(2..2, [Span::raw(SYM_TAKEN), Span::raw(" taken ")]);
    }
    let mut block = Block::new()
        .borders(Borders::TOP)
        .border_style(th.border())
        .padding(Padding::horizontal(1))
        .title(Line::from(title).style(th.bold()));
    if Line::from(legend.clone()).width() <= room {
        block = block.title(Line::from(legend).right_aligned());
    }
    let inner = block.inner(area);
    if inner.width < 4 || inner.height < 2 {
        frame.render_widget(block, area);
        return;
    }
    if points.is_empty() {
        frame.render_widget(
            Paragraph::new(Span::styled("(no diagram)", th.faint())).block(block),
            area,
        );
        return;
    }
    // Bounds from the points and the outline.
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    let flip = match side {
        DiagramSide::Left => -1.0,
        DiagramSide::Right => 1.0,
    };
    let body: Vec<(f64, f64)> = view.outline.iter().map(|(z, y)| (flip * z, *y)).collect();
    for (x, y) in points
        .iter()
        .map(|p| (across(p), p.y))
        .chain(body.iter().copied())
    {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    let cols = f64::from(inner.width);
    let rows = f64::from(inner.height);
    // Metres per column; a row is two columns' worth.
    let s = ((x1 - x0) / (cols - 1.0))
        .max((y1 - y0) / (2.0 * (rows - 1.0)))
        .max(1e-6);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let xb = [cx - s * cols / 2.0, cx + s * cols / 2.0];
    let yb = [cy - s * rows, cy + s * rows];

    let todo: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.kind == PointKind::Todo || !symbol(p))
        .map(|p| (across(p), p.y))
        .collect();
    let faint = th.canvas(Color::DarkGray);
    let fill = th.canvas(Color::Rgb(70, 60, 45));
    let pts: Vec<(f64, f64)> = points.iter().map(|p| (across(p), p.y)).collect();
    let canvas = Canvas::default()
        .block(block)
        .marker(Marker::Braille)
        .x_bounds(xb)
        .y_bounds(yb)
        .paint(move |ctx| {
            // The body filled first, so the protocol's points and strokes read on it.
            ctx.draw(&Points {
                coords: &body,
                color: fill,
            });
            ctx.layer();
            for pair in pts.windows(2) {
                let (a, b) = (pair[0], pair[1]);
                if ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt() < 0.3 {
                    ctx.draw(&ratatui::widgets::canvas::Line::new(
                        a.0, a.1, b.0, b.1, faint,
                    ));
                }
            }
            ctx.draw(&Points {
                coords: &todo,
                color: faint,
            });
        });
    frame.render_widget(canvas, area);

    // Taken, flagged and current points as symbols on top, in that order so the current
    // one is never hidden.
    let buf = frame.buffer_mut();
    let order = [
        (PointKind::Taken, SYM_TAKEN, Style::new()),
        (PointKind::Flagged, SYM_FLAGGED, th.flagged()),
        (PointKind::Current, SYM_CURRENT, th.current()),
    ];
    for (kind, sym, style) in order {
        for p in points.iter().filter(|p| p.kind == kind && symbol(p)) {
            if let Some((x, y)) = cell_of(inner, xb, yb, across(p), p.y) {
                put(buf, x, y, sym, style);
            }
        }
    }
    // The side to stand on, in large type, in the corner away from the head (above the
    // croup, where the outline leaves room).
    let rows = big_word(&view.side_word);
    let width = rows.first().map_or(0, |r| r.chars().count());
    let width16 = len_u16(width);
    if width > 0 && inner.width >= width16 + 2 && inner.height >= 8 {
        let x = match side {
            DiagramSide::Left => inner.x + inner.width - width16,
            DiagramSide::Right => inner.x,
        };
        for (k, row) in rows.iter().enumerate() {
            for (j, ch) in row.chars().enumerate() {
                if ch != ' ' {
                    put(
                        buf,
                        x + len_u16(j),
                        inner.y + len_u16(k),
                        ch.encode_utf8(&mut [0; 4]),
                        th.bold(),
                    );
                }
            }
        }
    }
}

/// `word` (capitals of LEFT, RIGHT, MIDLINE) in block letters three rows tall.
fn big_word(word: &str) -> Vec<String> {
    let glyph = |c: char| -> Option<[&'static str; 3]> {
        Some(match c {
            'L' => ["█  ", "█  ", "█▄▄"],
            'E' => ["█▀▀", "█▀ ", "█▄▄"],
            'F' => ["█▀▀", "█▀ ", "█  "],
            'T' => ["▀█▀", " █ ", " █ "],
            'R' => ["█▀▄", "█▀▄", "█ █"],
            'I' => ["█", "█", "█"],
            'G' => ["█▀▀", "█ ▄", "█▄█"],
            'H' => ["█ █", "█▀█", "█ █"],
            'M' => ["█▄ ▄█", "█ ▀ █", "█   █"],
            'D' => ["█▀▄", "█ █", "█▄▀"],
            'N' => ["█▄ █", "█ ▀█", "█  █"],
            _ => return None,
        })
    };
    let glyphs: Option<Vec<[&str; 3]>> = word.chars().map(glyph).collect();
    match glyphs {
        Some(g) if !g.is_empty() => (0..3)
            .map(|r| g.iter().map(|l| l[r]).collect::<Vec<_>>().join(" "))
            .collect(),
        _ => Vec::new(),
    }
}

/// The cell of the braille canvas in `inner` that (x, y) falls in (as ratatui maps it).
fn cell_of(inner: Rect, xb: [f64; 2], yb: [f64; 2], x: f64, y: f64) -> Option<(u16, u16)> {
    if x < xb[0] || x > xb[1] || y < yb[0] || y > yb[1] {
        return None;
    }
    let dots_x = f64::from(inner.width) * 2.0;
    let dots_y = f64::from(inner.height) * 4.0;
    let dx = ((x - xb[0]) * (dots_x - 1.0) / (xb[1] - xb[0])).round();
    let dy = ((yb[1] - y) * (dots_y - 1.0) / (yb[1] - yb[0])).round();
    // Both are in [0, dots - 1] by the bounds check, so the casts cannot wrap.
    let cx = (dx as u32 / 2).min(u32::from(inner.width.saturating_sub(1)));
    let cy = (dy as u32 / 4).min(u32::from(inner.height.saturating_sub(1)));
    Some((
        inner.x + u16::try_from(cx).ok()?,
        inner.y + u16::try_from(cy).ok()?,
    ))
}

/// Puts one symbol into a cell, replacing what was there.
fn put(buf: &mut Buffer, x: u16, y: u16, sym: &str, style: Style) {
    if let Some(cell) = buf.cell_mut((x, y)) {
        cell.set_symbol(sym);
        cell.set_style(style);
    }
}

/// The key hints ([`super::keys::hints`]), the longest variant that fits: the keys as
/// the help names them, then their short names, then fewer of them.
fn draw_keys(frame: &mut Frame, area: Rect, view: &CaptureView, th: Theme) {
    let hints = super::keys::hints(&view.keys);
    let w = usize::from(area.width);
    let build = |v: &[(&str, &str)]| {
        let mut spans = vec![Span::raw(" ")];
        for (i, (k, d)) in v.iter().enumerate() {
            if i > 0 {
                spans.push(Span::styled(" · ", th.faint()));
            }
            spans.push(Span::styled(k.to_string(), th.key()));
            spans.push(Span::raw(format!(" {d}")));
        }
        Line::from(spans)
    };
    // "Up" is hinted as the pair of arrows that select.
    let name = |b: &super::keys::Binding, short: bool| -> &'static str {
        match b.action {
            super::keys::Action::Select => "↑↓",
            super::keys::Action::Capture if !short && !view.keys.typing => "Enter/Space",
            super::keys::Action::Capture => "Enter",
            _ if short => b.short,
            _ => b.names,
        }
    };
    // Drop hints from before the last two (help and quit stay) until the line fits.
    let mut line = Line::default();
    'fit: for short in [false, true] {
        let mut keep: Vec<usize> = (0..hints.len()).collect();
        loop {
            let v: Vec<(&str, &str)> = keep
                .iter()
                .map(|&i| (name(hints[i].0, short), hints[i].1))
                .collect();
            line = build(&v);
            if line.width() <= w {
                break 'fit;
            }
            if keep.len() <= 1 {
                break;
            }
            let drop = keep.len().saturating_sub(3);
            keep.remove(drop);
        }
    }
    frame.render_widget(Paragraph::new(line), area);
}

/// The help overlay: every key that works in this session, centred over the screen.
fn draw_help(frame: &mut Frame, area: Rect, view: &CaptureView, th: Theme) {
    let table = super::keys::available(&view.keys);
    let keys: Vec<(&str, &str)> = table.iter().map(|b| (b.names, b.help)).collect();
    let width = area.width.saturating_sub(4).min(76);
    let inner_w = usize::from(width.saturating_sub(4));
    // The key column at most 16 wide: longer names wrap within it.
    let key_w = keys
        .iter()
        .map(|(k, _)| k.chars().count())
        .max()
        .unwrap_or(0)
        .min(14)
        + 2;
    let text_w = inner_w.saturating_sub(key_w).max(10);
    let mut lines = vec![Line::default()];
    for (k, d) in keys.iter().copied() {
        let names = wrap(k, key_w - 2);
        let text = wrap(d, text_w);
        for i in 0..names.len().max(text.len()) {
            let key = names.get(i).map_or("", String::as_str);
            lines.push(Line::from(vec![
                Span::styled(format!("{key:<key_w$}"), th.key()),
                Span::raw(text.get(i).cloned().unwrap_or_default()),
            ]));
        }
    }
    let height = len_u16(lines.len() + 2).min(area.height);
    let rect = Rect {
        x: area.x + (area.width - width) / 2,
        y: area.y + (area.height - height) / 2,
        width,
        height,
    };
    let block = Block::bordered()
        .border_style(th.bold())
        .title(Line::from(" Help: keys ").style(th.bold()))
        .padding(Padding::horizontal(1));
    // Clear the whole band of rows under the box, so no half words show beside it.
    frame.render_widget(
        Clear,
        Rect {
            x: area.x,
            width: area.width,
            ..rect
        },
    );
    frame.render_widget(Paragraph::new(lines).block(block), rect);
}

/// `text` cut to `width` characters, with an ellipsis when cut.
fn truncate(text: &str, width: usize) -> String {
    if text.chars().count() <= width {
        text.to_string()
    } else if width == 0 {
        String::new()
    } else {
        let mut s: String = text.chars().take(width - 1).collect();
        s.push('…');
        s
    }
}

/// `text` broken into lines of at most `width` characters at spaces (words longer than a
/// line are cut). Empty text gives no lines.
fn wrap(text: &str, width: usize) -> Vec<String> {
    let width = width.max(1);
    let mut out = Vec::new();
    let mut line = String::new();
    let mut len = 0;
    for word in text.split_whitespace() {
        let mut word: Vec<char> = word.chars().collect();
        loop {
            if len == 0 {
                if word.len() <= width {
                    line = word.iter().collect();
                    len = word.len();
                    break;
                }
                out.push(word[..width].iter().collect());
                word.drain(..width);
                if word.is_empty() {
                    break;
                }
                continue;
            }
            if len + 1 + word.len() <= width {
                line.push(' ');
                line.extend(word.iter());
                len += 1 + word.len();
                break;
            }
            out.push(std::mem::take(&mut line));
            len = 0;
        }
    }
    if len > 0 {
        out.push(line);
    }
    out
}

#[cfg(test)]
mod tests {
    use std::sync::OnceLock;

    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    use super::*;
    use crate::tui::view::{ReportPanel, SourcePanel};

    /// The canonical horse's marker rest positions, in protocol order, and its side
    /// outline.
    /// Marker (id, z, y) rest positions and the side outline.
    type SideLayout = (Vec<(String, f64, f64)>, Vec<(f64, f64)>);

    fn canonical() -> &'static SideLayout {
        static R: OnceLock<SideLayout> = OnceLock::new();
        R.get_or_init(|| {
            let c = crate::bundled::canonical().unwrap();
            (
                c.markers
                    .iter()
                    .map(|m| (m.id.clone(), m.position.z, m.position.y))
                    .collect(),
                crate::tui::view::side_outline(&c.skin.mesh.positions, 1.0),
            )
        })
    }

    fn rest() -> &'static [(String, f64, f64)] {
        &canonical().0
    }

    /// A marker session: the first `taken` markers taken, `skipped` ones skipped,
    /// `flagged` ones flagged, the current one the next after the taken ones.
    fn markers_view(taken: usize, skipped: &[&str], flagged: &[&str]) -> CaptureView {
        let protocol = crate::protocol::markers();
        let rows: Vec<Row> = protocol
            .iter()
            .enumerate()
            .map(|(i, m)| Row {
                id: m.id.clone(),
                state: if skipped.contains(&m.id.as_str()) {
                    RowState::Skipped
                } else if i < taken {
                    RowState::Taken
                } else {
                    RowState::Todo
                },
                flagged: flagged.contains(&m.id.as_str()),
                value: None,
            })
            .collect();
        let current = rows
            .iter()
            .position(|r| r.state == RowState::Todo)
            .unwrap_or(rows.len());
        let side = rows
            .get(current)
            .map_or(DiagramSide::Left, |r| DiagramSide::of(&r.id));
        let diagram = rows
            .iter()
            .enumerate()
            .filter_map(|(i, r)| {
                let (_, z, y) = rest().iter().find(|(id, _, _)| *id == r.id)?;
                let kind = if i == current {
                    PointKind::Current
                } else if r.flagged {
                    PointKind::Flagged
                } else if r.state == RowState::Taken {
                    PointKind::Taken
                } else {
                    PointKind::Todo
                };
                Some(DiagramPoint {
                    z: *z,
                    y: *y,
                    kind,
                    far: side.far(&r.id),
                })
            })
            .collect();
        let m = protocol.get(current);
        CaptureView {
            mode: Mode::Markers,
            rows,
            current,
            description: m.map(|m| m.landmark.clone()).unwrap_or_default(),
            role: m.map(|m| m.role.clone()).unwrap_or_default(),
            diagram,
            outline: canonical().1.clone(),
            diagram_side: side,
            side_word: m.map(|m| m.side.to_uppercase()).unwrap_or_default(),
            source: SourcePanel {
                name: "MicroScribe 3DX on /dev/ttyUSB0".into(),
                tip_mm: Some([412.3, -88.1, 1520.6]),
                pedal: false,
                input: None,
                disconnected: None,
            },
            last_distance_cm: None,
            status: "Touch the tip to the marker and press the pedal".into(),
            status_is_warning: false,
            report: ReportPanel::default(),
            rebase: None,
            check: None,
            end: None,
            weight_kg: None,
            keys: crate::tui::keys::KeyContext::default(),
            help: false,
            no_color: false,
        }
    }

    /// Mid-session: 40 markers in, one skipped, the last one flagged and checked.
    fn mid_session() -> CaptureView {
        let mut v = markers_view(39, &["l_barrel_widest"], &["l_tuber_ischii"]);
        v.last_distance_cm = Some(8.1);
        v.status = "CHECK l_tuber_ischii: 8.1 cm from where the fit expects it".into();
        v.status_is_warning = true;
        v.source.pedal = true;
        v.report = ReportPanel {
            rms_mm: Some(6.2),
            rms_pct: Some(0.38),
            flagged: vec![(
                "l_tuber_ischii".into(),
                "8.1 cm from where the fit of the others expects it".into(),
            )],
            estimated: 49,
            busy: Some("morphing 38 markers".into()),
            last_ms: Some(412.0),
            no_fit: None,
        };
        v
    }

    /// A tape session at `current` with `input` typed.
    fn tape_view(current: usize, input: &str) -> CaptureView {
        let protocol = crate::protocol::tape();
        let rows = protocol
            .iter()
            .enumerate()
            .map(|(i, t)| Row {
                id: t.id.clone(),
                state: if i == 3 {
                    RowState::Skipped
                } else if i < current {
                    RowState::Taken
                } else {
                    RowState::Todo
                },
                flagged: false,
                value: (i < current && i != 3).then(|| format!("{} cm", 40 + 5 * i)),
            })
            .collect();
        let t = &protocol[current];
        CaptureView {
            mode: Mode::Tape,
            rows,
            current,
            description: t.definition.clone(),
            role: format!("{} · {}", t.kind, t.instrument),
            diagram: Vec::new(),
            outline: Vec::new(),
            diagram_side: DiagramSide::Left,
            side_word: String::new(),
            source: SourcePanel {
                name: "tape measurements, typed".into(),
                input: Some(input.into()),
                ..SourcePanel::default()
            },
            last_distance_cm: None,
            status: "heart_girth: type the value with its unit, e.g. 182 cm".into(),
            status_is_warning: false,
            report: ReportPanel::default(),
            rebase: None,
            check: None,
            end: None,
            weight_kg: (current >= 10).then_some(168.75),
            keys: crate::tui::keys::KeyContext {
                tape: true,
                typing: true,
                input: !input.is_empty(),
                ..Default::default()
            },
            help: false,
            no_color: false,
        }
    }

    fn render(view: &CaptureView, w: u16, h: u16) -> Terminal<TestBackend> {
        let mut terminal = Terminal::new(TestBackend::new(w, h)).unwrap();
        terminal.draw(|f| draw(f, view)).unwrap();
        terminal
    }

    #[test]
    fn start_of_a_marker_session() {
        let v = markers_view(0, &[], &[]);
        insta::assert_snapshot!("start", render(&v, 80, 24).backend());
    }

    #[test]
    fn a_right_side_marker_turns_the_side_view() {
        let protocol = crate::protocol::markers();
        let first_right = protocol
            .iter()
            .position(|m| m.id.starts_with("r_"))
            .unwrap();
        let v = markers_view(first_right, &[], &["l_olecranon"]);
        assert_eq!(v.diagram_side, DiagramSide::Right);
        let text = format!("{}", render(&v, 80, 24).backend());
        assert!(text.contains("Right side, head right"), "{text}");
        insta::assert_snapshot!("right_side", text);
        // The same session one marker earlier is seen from the left, head left.
        let v = markers_view(first_right - 1, &[], &[]);
        let text = format!("{}", render(&v, 80, 24).backend());
        assert!(text.contains("Left side, head left"), "{text}");
    }

    #[test]
    fn mid_session_with_a_flag_and_a_check() {
        insta::assert_snapshot!("mid_session", render(&mid_session(), 80, 24).backend());
    }

    #[test]
    fn help_overlay() {
        let mut v = mid_session();
        v.help = true;
        insta::assert_snapshot!("help", render(&v, 80, 24).backend());
    }

    #[test]
    fn tape_with_typed_input() {
        let v = tape_view(10, "182.5 c");
        insta::assert_snapshot!("tape", render(&v, 80, 24).backend());
    }

    #[test]
    fn tape_retake_shows_the_value_entered() {
        // On a measurement already taken: its value beside the tick and above the entry.
        let mut v = tape_view(10, "");
        v.current = 6;
        let screen = format!("{:?}", render(&v, 80, 24).backend());
        assert!(
            screen.contains("was 70 cm; type again to replace it"),
            "{screen}"
        );
        assert!(
            screen.contains("stifle_height         stick    70 cm"),
            "{screen}"
        );
    }

    #[test]
    fn tape_help() {
        let mut v = tape_view(10, "");
        v.help = true;
        insta::assert_snapshot!("tape_help", render(&v, 80, 24).backend());
    }

    #[test]
    fn disconnected_arm() {
        let mut v = markers_view(12, &[], &[]);
        v.source.tip_mm = None;
        v.source.disconnected = Some("no reply from /dev/ttyUSB0 for 2 s (cable or power?)".into());
        v.status = "Arm disconnected: capture paused; reconnect and it resumes".into();
        v.status_is_warning = true;
        insta::assert_snapshot!("disconnected", render(&v, 80, 24).backend());
    }

    #[test]
    fn rebasing_banner() {
        let mut v = markers_view(52, &[], &[]);
        v.rebase = Some((3, Some(1.8)));
        v.status = "Re-basing: touch a marker you already took".into();
        insta::assert_snapshot!("rebase", render(&v, 80, 24).backend());
    }

    #[test]
    fn a_large_terminal() {
        let mut v = mid_session();
        v.report.flagged.push((
            "r_olecranon".into(),
            "left and right differ by 4.2 cm in height".into(),
        ));
        insta::assert_snapshot!("large", render(&v, 120, 40).backend());
    }

    #[test]
    fn a_narrow_terminal() {
        insta::assert_snapshot!("narrow", render(&mid_session(), 60, 20).backend());
    }

    #[test]
    fn a_too_small_terminal() {
        insta::assert_snapshot!("too_small", render(&mid_session(), 36, 8).backend());
    }

    #[test]
    fn no_color_has_no_colours_and_still_shows_current_and_flagged() {
        for mut v in [mid_session(), tape_view(10, "182 cm")] {
            v.no_color = true;
            v.rebase = Some((1, None));
            for help in [false, true] {
                v.help = help;
                let t = render(&v, 80, 24);
                let buf = t.backend().buffer();
                for cell in buf.content() {
                    assert_eq!(cell.fg, Color::Reset, "{:?}", cell);
                    assert_eq!(cell.bg, Color::Reset, "{:?}", cell);
                }
            }
        }
        let mut v = mid_session();
        v.no_color = true;
        let t = render(&v, 80, 24);
        let text: String = t
            .backend()
            .buffer()
            .content()
            .iter()
            .map(|c| c.symbol())
            .collect();
        assert!(text.contains(SYM_CURRENT));
        assert!(text.contains(SYM_FLAGGED));
    }

    #[test]
    fn every_size_draws_without_panicking() {
        let mut views = vec![
            mid_session(),
            tape_view(29, "40.5 in"),
            markers_view(89, &[], &[]),
        ];
        let mut v = mid_session();
        v.help = true;
        v.rebase = Some((0, None));
        views.push(v);
        let mut empty = markers_view(0, &[], &[]);
        empty.rows.clear();
        empty.diagram.clear();
        empty.current = 5;
        views.push(empty);
        for v in &views {
            for w in (0..=130).step_by(7) {
                for h in (0..=45).step_by(3) {
                    render(v, w, h);
                }
            }
        }
    }

    #[test]
    fn wrap_breaks_at_spaces_and_cuts_long_words() {
        assert_eq!(wrap("a bb ccc", 4), vec!["a bb", "ccc"]);
        assert_eq!(wrap("abcdefgh", 3), vec!["abc", "def", "gh"]);
        assert!(wrap("", 5).is_empty());
        assert_eq!(truncate("abcdef", 4), "abc…");
    }
}
