"""How the participant's panel fits the screen, and what the served page adds to viser's client.

viser's floating panel is one scrolled column: with a few keyframes the editor's buttons, the
preview and the camera buttons fell below an 800-px screen, and scrolling to them scrolled the
timer away (issue 22). Here:

- `PAGE_HEAD`, added to the served page's <head> (before viser's app runs):
  - a style that hides viser's own server panel (connection address, Save Canvas, scene tree,
    developer settings) at all times. viser shows it whenever a tab has no GUI yet, so a second
    tab (or a reload) showed it until the page's loop had built that tab's controls;
  - the panel as tall as the window (viser caps it at 770 px), the banner with the timer stuck to
    the panel's top, the chosen survey answer clearly marked;
  - `FIT_SCRIPT`: the blocks that may grow without bound, the keyframe list (`LIST_CLASS`), the
    instructions (`TEXT_CLASS`) and a message (`MSG_CLASS`), get a height limit and their own
    scroll bar as soon as the panel's content is taller than the panel, in that order, so every
    button stays in view;
  - `CLICK_AFTER_INPUT_SCRIPT`: a click on a button that follows a keystroke by less than
    `CLICK_AFTER_INPUT_MS` is held back until then. viser's client sends GUI updates through ONE
    throttled sender that keeps only the latest message: typing and pressing Save at once
    replaced the text's last update by the click, and the log kept the text without its last
    words while the page showed them all. Held back, the text's last update goes first.
- `columns_style(handles, n)`: a per-tab <style> (in an HTML element of that tab's panel) that
  sets the given controls n to a row; viser gives each button its GUI id as DOM id.
"""

from __future__ import annotations

from typing import Iterable

#: the class of the marker inside the keyframe list's folder and of the instructions block
LIST_CLASS = "ckf-list"
TEXT_CLASS = "ckf-text"
#: a message (a preview's sentence and hint): the last to get a scroll bar
MSG_CLASS = "ckf-msg"
BANNER_CLASS = "ckf-banner"
#: a click this soon after the last keystroke waits until this much time has passed (viser's
#: client throttles GUI updates to one per 50 ms; three windows of margin)
CLICK_AFTER_INPUT_MS = 150
#: the smallest heights the fit script leaves the list and the instructions (px)
MIN_LIST_PX = 76
MIN_TEXT_PX = 64
MIN_MSG_PX = 56

STYLE = f"""<style>
/* viser's own server panel (connection address, Save Canvas, scene tree, dev settings) */
div:has(> .mantine-Stack-root > .mantine-TextInput-root input[value^="ws"]) {{display:none !important}}
/* the floating panel as tall as the window (viser: at most 48.125rem) */
div[style*="max-height: calc(48.125rem"] {{max-height:calc(100vh - 80px) !important}}
/* the banner (phase, mode, task, time left) stays at the panel's top */
.mantine-ScrollArea-content div:has(.{BANNER_CLASS}) {{overflow:clip !important}}
div:has(> div > .{BANNER_CLASS}) {{position:sticky; top:0; z-index:20; background:var(--mantine-color-body)}}
.{TEXT_CLASS}, .{MSG_CLASS} {{overflow-y:auto; overscroll-behavior:contain}}
.{TEXT_CLASS} p {{margin:0 0 0.4em 0}}
/* the keyframe list's folder scrolls by itself when the fit script limits its height */
.mantine-Paper-root:has(.{LIST_CLASS}) > div:has(.{LIST_CLASS}) {{overflow-y:auto; overscroll-behavior:contain}}
</style>"""

FIT_SCRIPT = f"""<script>(function(){{
function box(sel, up){{ var m = document.querySelector(sel); if (!m) return null;
  if (up) {{ var p = m.closest('.mantine-Paper-root'); if (!p) return null;
    for (var c = p.firstElementChild; c; c = c.nextElementSibling) if (c.contains(m)) return c; return null; }}
  return m; }}
function fit(){{
  var banner = document.querySelector('.{BANNER_CLASS}'); if (!banner) return;
  var vp = banner.closest('.mantine-ScrollArea-viewport'); if (!vp) return;
  var list = box('.{LIST_CLASS}', true), text = box('.{TEXT_CLASS}', false);
  var parts = [[list, {MIN_LIST_PX}], [text, {MIN_TEXT_PX}]];
  document.querySelectorAll('.{MSG_CLASS}').forEach(function(m){{ parts.push([m, {MIN_MSG_PX}]); }});
  parts = parts.filter(function(p){{ return p[0]; }});
  parts.forEach(function(p){{ p.cur = p[0].style.maxHeight; p[0].style.maxHeight = 'none'; }});
  var over = vp.scrollHeight - vp.clientHeight;
  parts.forEach(function(p){{
    var h = p[0].getBoundingClientRect().height, want = 'none';
    if (over > 0 && h > p[1]) {{ var cut = Math.min(over, h - p[1]); over -= cut; want = Math.floor(h - cut) + 'px'; }}
    p[0].style.maxHeight = want;
  }});
}}
var queued = false;
function later(){{ if (queued) return; queued = true; requestAnimationFrame(function(){{ queued = false; fit(); }}); }}
function start(){{ new MutationObserver(later).observe(document.body, {{childList:true, subtree:true, characterData:true}});
  window.addEventListener('resize', later); setInterval(later, 1000); later(); }}
if (document.body) start(); else document.addEventListener('DOMContentLoaded', start);
window.__ckfFit = fit;
}})();</script>"""

CLICK_AFTER_INPUT_SCRIPT = f"""<script>(function(){{
var last = -1e9;
function typed(){{ last = performance.now(); }}
document.addEventListener('input', typed, true);
document.addEventListener('keydown', function(e){{ if (e.target && e.target.tagName !== 'BUTTON') typed(); }}, true);
document.addEventListener('click', function(e){{
  if (e.__ckfHeld) return;
  var b = e.target && e.target.closest ? e.target.closest('button') : null; if (!b) return;
  var wait = last + {CLICK_AFTER_INPUT_MS} - performance.now(); if (wait <= 0) return;
  e.stopImmediatePropagation(); e.preventDefault();
  setTimeout(function(){{ var ev = new MouseEvent('click', {{bubbles:true, cancelable:true, view:window}});
    ev.__ckfHeld = true; b.dispatchEvent(ev); }}, wait);
}}, true);
}})();</script>"""

PAGE_HEAD = STYLE + FIT_SCRIPT + CLICK_AFTER_INPUT_SCRIPT
#: for the experimenter's page: viser's server panel hidden, nothing else
EXPERIMENTER_HEAD = ("<style>div:has(> .mantine-Stack-root > .mantine-TextInput-root input[value^=\"ws\"])"
                     "{display:none !important}</style>")


def columns_style(handles: Iterable, n: int = 2) -> str:
    """A <style> that sets these viser controls `n` to a row: buttons by their DOM ids (viser's GUI
    ids), labelled inputs by their label's `for` (then the label goes above the field)."""
    sel_b, sel_i = [], []
    for h in handles:
        uid = str(h._impl.uuid)  # noqa: SLF001 - viser renders it as the control's DOM id
        if getattr(h._impl, "is_button", False):
            sel_b.append(f'div:has(> button[id="{uid}"])')
        else:
            sel_i.append(f'div:has(> .mantine-Flex-root label[for="{uid}"])')
    if not (sel_b or sel_i):
        return ""
    width = f"width:calc({100 / n:.4f}% - 2 * var(--mantine-spacing-xs))"
    out = "<style>"
    if sel_b:
        out += ",".join(sel_b) + "{display:inline-block;vertical-align:top;box-sizing:border-box;" + width + "}"
    if sel_i:
        out += (",".join(sel_i) + f"{{display:inline-block;vertical-align:top;box-sizing:border-box;width:{100 / n:.4f}%}}"
                + ",".join(s + " > .mantine-Flex-root" for s in sel_i) + "{flex-direction:column;align-items:stretch}"
                + ",".join(s + " > .mantine-Flex-root > div:first-child" for s in sel_i) + "{width:auto !important}")
    return out + "</style>"
