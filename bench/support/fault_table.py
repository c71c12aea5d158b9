"""The fault benchmark's report: a table, one row a finding, and the last line's figures."""

from __future__ import annotations

from typing import Any


def print_table(figures: dict[str, Any]) -> None:
    """The findings as ``name  value`` rows (``None`` where a phase did not run)."""
    rows = [("fuzzed messages (all keys + goal queryable)", figures.get("fuzzed_messages")),
            ("  refusals expected / counted",
             f"{figures.get('fuzz_refusals_expected')} / {figures.get('fuzz_refusals_counted')}"),
            ("  goal queries answered", f"{figures.get('fuzz_goal_replies')} of "
                                        f"{figures.get('fuzz_goal_queries')}"),
            ("daemon crashes", figures.get("daemon_crashes")),
            ("infeasible plans sent / accepted", f"{figures.get('infeasible_plans_sent')} / "
                                                 f"{figures.get('infeasible_plans_accepted')}"),
            ("  robot base moved [mm]", figures.get("infeasible_base_moved_mm")),
            ("planner kills / falls / ok", f"{figures.get('planner_kill_trials')} / "
                                           f"{figures.get('planner_kill_falls')} / "
                                           f"{figures.get('planner_kill_ok')}"),
            ("link cuts / falls / ok", f"{figures.get('link_cut_trials')} / "
                                       f"{figures.get('link_cut_falls')} / "
                                       f"{figures.get('link_cut_ok')}"),
            ("gait deadline misses under load (robot periods)",
             f"{figures.get('gait_deadline_misses_under_load')} of "
             f"{figures.get('robot_periods_under_load')} (before: "
             f"{figures.get('before_gait_deadline_misses_under_load')} of "
             f"{figures.get('before_robot_periods_under_load')})"),
            ("gait ticks over 10 ms under load",
             f"{figures.get('gait_ticks_over_period_under_load')} of "
             f"{figures.get('gait_ticks_under_load')} (before: "
             f"{figures.get('before_gait_ticks_over_period_under_load')} of "
             f"{figures.get('before_gait_ticks_under_load')})"),
            ("gait tick p99 / max under load [ms]",
             f"{figures.get('gait_tick_p99_under_load_ms')} / "
             f"{figures.get('gait_tick_max_under_load_ms')} (before: "
             f"{figures.get('before_gait_tick_p99_under_load_ms')} / "
             f"{figures.get('before_gait_tick_max_under_load_ms')})"),
            ("load average (1 min) before / after",
             f"{figures.get('load_average_1min')} (before: "
             f"{figures.get('before_load_average_1min')})"),
            ("depth under load [fps]", figures.get("load_depth_fps")),
            ("unauthorized goals sent / accepted",
             f"{figures.get('unauthorized_goals_sent')} / "
             f"{figures.get('unauthorized_goals_accepted')}"),
            ("unauthorized commands accepted", figures.get("unauthorized_commands_accepted")),
            ("stalls: trials / mid-swing / falls / not on both feet",
             f"{figures.get('stall_trials')} / {figures.get('stall_mid_swing')} / "
             f"{figures.get('stall_falls')} / {figures.get('stall_not_on_both_feet')}"),
            ("stalls, the driver holding: falls / not on both feet",
             f"{figures.get('stall_hold_falls')} / {figures.get('stall_hold_not_on_both_feet')}"),
            ("unauthorized state messages sent / accepted",
             f"{figures.get('unauthorized_states_sent')} / "
             f"{figures.get('unauthorized_states_accepted')}")]
    width = max(len(r[0]) for r in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value}")


def last_line(figures: dict[str, Any]) -> dict[str, Any]:
    """The JSON object of the last line: the headline figures first, then every scalar one."""
    keys = ("planner_kill_trials", "planner_kill_falls", "link_cut_trials", "link_cut_falls",
            "unauthorized_goals_sent",
            "unauthorized_goals_accepted", "unauthorized_commands_accepted", "fuzzed_messages",
            "daemon_crashes", "infeasible_plans_sent", "infeasible_plans_accepted",
            "gait_deadline_misses_under_load", "gait_tick_p99_under_load_ms")
    last: dict[str, Any] = {k: figures[k] for k in keys if k in figures}
    last.update({k: v for k, v in figures.items() if k not in last and (not isinstance(
        v, (list, dict)) or k.endswith("load_average_1min") or k == "load_runs")})
    return last
