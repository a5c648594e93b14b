"""The editor's planner options in a real Chromium: strategy, anytime plans, stage-1 preview.

What the page showed, and when, is recorded in the page itself (a MutationObserver
notes the first time each phrase appears in the DOM), so a state that lasts only a
few hundred milliseconds is still seen.
"""

from __future__ import annotations

import pytest

from .conftest import wait_for

pytestmark = pytest.mark.browser

WATCH = """(keys) => {
  window.__keys = keys;
  window.__seen = {};
  const check = () => {
    const text = document.body.innerText;
    for (const key of window.__keys) {
      if (!(key in window.__seen) && text.includes(key)) window.__seen[key] = performance.now();
    }
  };
  if (!window.__observer) {
    window.__observer = new MutationObserver(check);
    window.__observer.observe(document.body, {subtree: true, childList: true, characterData: true});
  }
  check();
}"""


def watch(page, *phrases: str) -> None:
    """Start noting when each phrase first appears on the page."""
    page.evaluate(WATCH, list(phrases))


def seen(page) -> dict[str, float]:
    """Phrase -> page time [ms] it first appeared (since watch)."""
    return page.evaluate("() => window.__seen")


def open_advanced(page) -> None:
    combobox = page.get_by_role("combobox", name="Strategy", exact=True)
    if not combobox.is_visible():
        page.get_by_text("Advanced", exact=True).first.click()
        combobox.wait_for(timeout=10_000)


def reset_status(page, app) -> None:
    """Put the status line back to "Ready." and wait until the page shows it (the last
    test's "Solved revision ..." must not count for this one)."""
    app.solve_panel.show_progress(0.0, "Ready.")
    page.get_by_text("Ready.", exact=True).first.wait_for(timeout=10_000)


def choose(page, label: str, option: str) -> None:
    page.get_by_role("combobox", name=label, exact=True).click()
    page.get_by_role("option", name=option, exact=True).click()


def test_paper_strategy_from_the_browser_shows_stage_1_then_the_verified_plan(fresh):
    """Choosing "paper" in Advanced's Strategy (the library's spelling) greys out Time
    budget and makes Solve run the paper's two-stage method; the page shows the stage-1
    trajectory marked "unverified, stage 1" first and the verified plan after it."""
    page, app = fresh.page, fresh.app
    open_advanced(page)
    budget = page.locator('xpath=//label[normalize-space()="Time budget [s]"]/following::input[1]')
    assert budget.is_enabled()
    choose(page, "Strategy", "paper")
    wait_for(lambda: app.solve_panel.strategy_key == "paper", 10, "strategy paper on the server")
    wait_for(budget.is_disabled, 10, "Time budget disabled")
    started = []
    app.worker.on_start = started.append
    app.results.show("No plan shown.")
    page.get_by_text("No plan shown.", exact=True).first.wait_for(timeout=10_000)
    reset_status(page, app)
    watch(page, "unverified, stage 1", "Verified plan")
    try:
        page.get_by_role("button", name="Solve").click()
        wait_for(lambda: app.last_outcome is not None, 120, "the solve to end")
    finally:
        app.worker.on_start = None
    assert started and started[-1].strategy == "paper"
    assert app.plan is not None and app.plan.verified, app.last_outcome
    assert app.plan.metrics.extras["seed"] == "off"
    wait_for(lambda: "Verified plan" in seen(page), 10, "the verified plan on the page")
    times = seen(page)
    assert "unverified, stage 1" in times, times
    assert times["unverified, stage 1"] < times["Verified plan"], times
    choose(page, "Strategy", "best")
    wait_for(budget.is_enabled, 10, "Time budget enabled again")


def test_best_strategy_shows_its_first_plan_before_the_search_ends(fresh):
    """With the default strategy the first verified plan appears on the page ("first
    plan: ...") before the solve ends, and the results at the end show the total
    displacement of the planner's final plan."""
    page, app = fresh.page, fresh.app
    reset_status(page, app)
    watch(page, "first plan:", "Solved revision")
    page.get_by_role("button", name="Solve").click()
    wait_for(lambda: app.last_outcome is not None, 120, "the solve to end")
    plan = app.last_outcome.plan
    assert plan is not None and plan.verified, app.last_outcome
    wait_for(lambda: "Solved revision" in seen(page), 10, "the end of the solve on the page")
    times = seen(page)
    assert "first plan:" in times and times["first plan:"] <= times["Solved revision"], times
    figure = f"| total displacement | {plan.metrics.total_displacement:.2f} m |"
    assert figure in app.results.text.content
    page.get_by_text(f"{plan.metrics.total_displacement:.2f} m", exact=True).first.wait_for(
        timeout=10_000
    )
