"""Shared test set-up: every test's markers, the snapshots' Textual, an isolated database.

The markers (registered in pyproject.toml) are given here, in one table, not in the modules:

``slow``
    left out of the fast tier, ``pytest -m "not slow"``, the loop to work in (under 90 s);
``process``
    spawns real processes (lim-core, lim-tui, a second store holder, worker pools);
``tui``
    drives lim-tui through Textual's pilot or compares its snapshots;
``accuracy``
    a statistical claim over seed blocks (``LIM_TEST_BLOCK`` rotates the block);
``browser``
    needs headless Chromium.

tests/test_markers.py keeps the table honest: it lists every test module, names only tests
that exist, and a test that spawns a process or drives the TUI carries that marker.
"""

from __future__ import annotations

from pathlib import Path

import pytest

#: Markers of every test module: ``"*"`` for all its tests, a test function's name for it
#: (all its parametrisations); a test gets the markers of both.
MARKS: dict[str, dict[str, str]] = {
    "test_accuracy.py": {"*": "accuracy slow"},
    "test_actuator.py": {
        "test_command_driven_model_beats_the_achieved_angle_one_fed_commands": "accuracy slow",
    },
    "test_admissible_inputs.py": {},  # in process, refused before simulating
    "test_architecture.py": {
        "test_core_and_data_never_import_textual": "process slow",
        "test_no_layer_names_the_ship_outside_its_own_modules": "slow",
    },
    "test_bad_input_corpus.py": {"test_in_a_real_process_too": "process slow"},
    # a campaign each; test_bad_input_corpus keeps the fast tier's bad input
    "test_bad_input_design.py": {"*": "slow"},
    "test_bad_input_realship.py": {"*": "slow"},
    "test_bad_input_store.py": {"test_in_a_real_process_too": "process"},
    "test_bounded_reads.py": {"test_in_a_real_process_a_bad_file_ends_at_once": "process slow"},
    "test_cli_decide_groups.py": {},
    "test_cli_models.py": {
        # the module's campaign runs lim-core batch in the fast tier
        "test_batch_never_overrides_an_analysts_decision": "slow",
        "test_batch_writes_the_model_and_reports_every_key": "slow",
    },
    "test_cli_pipes.py": {  # every command, in real processes, on a batch campaign
        "test_a_closed_pipe_exits_141_and_says_nothing": "process slow",
        "test_help_and_version_into_a_closed_pipe_too": "process slow",
        "test_head_c_1_reads_one_byte_and_lim_core_stays_quiet": "process slow",
        "test_a_full_disk_on_stdout_is_74_naming_what_was_stored": "process slow",
        "test_stored_work_whose_report_cannot_be_written_is_stored_once_and_said":
            "process slow",
        "test_in_process_a_full_stdout_after_a_decision_is_74_and_names_it": "slow",
    },
    "test_cli_exit_codes.py": {  # in process; the commands that simulate first are slow
        "test_a_newer_or_damaged_database_is_exit_2_and_kept_as_it_was": "slow",
    },
    "test_cli_plant_simulate.py": {},
    # a batch campaign for the module; each long command in process and in real ones
    "test_cli_progress.py": {
        "*": "slow",
        "test_silent_when_stderr_is_piped": "process",
        "test_a_bar_on_stderr_when_it_is_a_terminal": "process",
    },
    "test_cli_unix.py": {  # python -m lim.core starts Python twice; bash runs the completion
        "test_python_m_lim_core_is_lim_core": "process",
        "test_bash_completes_commands_options_channels_and_plants": "process slow",
    },
    # Dask's import and an in-process scheduler, a sweep's and the MPC's set-up: 1-6 s each
    "test_cli_refusals.py": {"*": "slow"},
    "test_cli_store_commands.py": {
        "test_sweep_in_worker_processes_matches_in_process": "process slow",
        "test_sweep_killed_then_rerun_completes_without_duplicates": "process slow",
    },
    # a batch campaign for the module; test_cli_models keeps one in the fast tier
    "test_coupled.py": {"*": "slow"},
    "test_criteria.py": {},
    "test_design.py": {
        "test_a_small_std_ranks_below_the_papers_because_its_models_drown_in_the_gusts":
            "accuracy slow",
        "test_batch_warns_about_its_grid_and_strict_refuses": "slow",
        "test_delta_ranks_the_table1_periods_first": "accuracy slow",
        "test_many_seeds_rank_table1_periods_above_long_admissible_ones": "accuracy slow",
        "test_the_robots_default_periods_come_from_the_shared_rule": "slow",
    },
    "test_docs.py": {},
    "test_dynamics.py": {},
    # closed-loop runs of 60-120 s with one or two MPCs: 1-4 s each
    "test_envelope.py": {
        "test_the_single_lim_is_flagged_off_its_point_and_the_family_is_not": "slow",
        "test_mpc_runs_a_family_file_and_warns_of_the_off_point_single": "slow",
    },
    "test_errors.py": {},
    "test_export.py": {},
    "test_family.py": {"test_each_point_gets_its_campaign_and_a_model_that_carries_it": "slow"},
    "test_identification.py": {},
    "test_input_map.py": {},
    "test_interrupts.py": {"*": "process slow"},  # lim-core sweep --workers 2, signalled
    "test_lim_model.py": {},
    "test_markers.py": {},
    "test_measured.py": {"test_import_memory_is_bounded_by_the_numbers": "slow"},
    "test_measured_e2e.py": {"test_the_real_ship_path_end_to_end": "accuracy slow"},
    "test_four_eyes.py": {  # in process, ten trials
        "test_the_cli_decides_as_second_and_reports_the_agreement": "slow",  # 21 commands
        "test_the_report_has_the_agreement_table_only_with_second_decisions": "slow",  # 7 s
    },
    "test_four_eyes_processes.py": {"*": "process slow"},
    "test_migration.py": {},
    "test_model_analysis.py": {},
    "test_model_checks.py": {
        # 8 held steps of 400 s of the plant
        "test_combined_held_steps_move_every_input_at_once_against_the_plant": "slow",
    },
    "test_mpc.py": {
        "test_short_closed_loop_on_the_nonlinear_plant_is_stable_and_deterministic": "slow",
        "test_stepper_agrees_with_the_batch_kernel_and_the_generic_path": "slow",
        "test_the_offset_statement_names_the_weighted_outputs_and_the_mean_errors": "slow",
        "test_the_mpc_table_fits_80_columns_when_piped": "process slow",
    },
    "test_output_paths.py": {
        "test_no_output_option_names_the_database_or_its_companions": "process slow",
        "test_another_database_in_use_is_never_written_over": "process slow",
        "test_a_backup_replaces_an_idle_database_only_with_force": "process slow",
        "test_an_output_is_replaced_only_with_force": "process slow",
    },
    "test_packaging.py": {
        "test_the_commit_is_the_checkouts_when_run_from_one": "process",
        "test_a_copy_inside_some_other_repository_does_not_take_its_commit": "process",
        "test_the_sdist_and_its_wheel_ship_the_license_py_typed_and_the_commit": "process slow",
    },
    "test_plan.py": {},
    "test_plant_calibration.py": {},
    "test_plant_failures.py": {  # in process a few tenths of a second each
        "test_in_worker_processes_too": "process slow",
        "test_a_failed_batch_leaves_no_database_it_created": "process slow",
    },
    "test_plant_settings.py": {
        "test_a_sweep_in_worker_processes_stores_the_plant_it_can_rebuild": "process slow",
    },
    "test_ports.py": {},
    "test_public_api.py": {"test_importing_lim_core_loads_no_stage": "process"},
    "test_report.py": {
        "*": "slow",  # a batch campaign and its report, built once for the module
        "test_a_real_browser_shows_every_figure_and_no_error": "browser process",
        "test_the_pdf_is_printed_from_the_same_html_with_every_figure": "browser process",
        "test_wilson_and_kappa_known_values": "fast",
        "test_a_database_without_trials_is_refused": "fast",
    },
    # three sweeps (worker processes, a Dask cluster of processes) of one campaign
    "test_reproducible_models.py": {"*": "process slow"},
    "test_rescreen.py": {
        "test_kill_9_leaves_the_old_screening_or_a_complete_new_one": "process slow",
    },
    "test_runaway_sizes.py": {},  # refused from the numbers (4 s, most of it the plant)
    "test_robot_accuracy.py": {
        "test_poles_have_exact_integrators_and_no_growing_mode": "accuracy slow",
        "test_from_rest_and_60_s_ahead_meet_the_targets": "accuracy slow",
        "test_held_steps_follow_the_plant": "accuracy slow",
        "test_each_channel_fits_only_what_it_drives_with_the_kinematic_coupling": "accuracy slow",
        "test_lim_core_batch_runs_the_robot_in_an_empty_folder": "slow",
    },
    "test_robot_plant.py": {},
    "test_plant_authoring.py": {  # the battery on the docs' small plant is in the fast tier
        "test_the_built_in_plants_pass": "slow",  # 3-5 s (robot), 16-27 s (the ship's numpy path)
        "test_an_installed_plant_package_is_found_by_name_from_another_directory":
            "process slow",
        "test_a_plant_without_channel_defaults_goes_through_batch_and_the_mpc": "slow",
        "test_the_robot_runs_stable_with_the_generic_tuning": "slow",
        "test_a_derived_channel_with_criteria_limits_gets_the_design_s_grid_in_batch": "slow",
    },
    "test_screening.py": {},
    "test_selection.py": {
        "test_each_set_has_as_many_trials_as_the_approved_set_and_is_what_it_says": "slow",
        "test_same_blocks_same_study_bit_for_bit": "slow",
        "test_each_method_is_fitted_on_the_same_sets_and_reported_side_by_side": "slow",
        "test_the_cli_prints_a_table_per_method": "slow",
        "test_under_a_current_the_drift_nuisance_removes_the_selection_bias": "accuracy slow",
    },
    "test_signals.py": {},
    "test_simulate.py": {"test_rk4_agrees_with_solve_ivp_on_a_short_trial": "slow"},
    "test_stamp.py": {},
    "test_store.py": {},
    "test_store_check.py": {
        "test_backup_is_consistent_while_another_process_writes": "process slow",
        "test_lim_tui_offers_the_check_when_the_database_is_damaged": "tui",
    },
    "test_store_group_processes.py": {"*": "process slow"},
    "test_store_groups.py": {"test_a_group_of_thousands_is_one_transaction": "slow"},
    "test_store_model_summaries.py": {},
    "test_store_processes.py": {
        "*": "process slow",
        "test_lim_tui_creates_sweeps_and_identifies_while_lim_core_works_on_the_file": "tui",
    },
    "test_store_reliability.py": {
        "*": "process",
        "test_a_checkpoint_cut_after_page_1_opens_and_loses_nothing": "slow",
        "test_a_full_disk_loses_no_decision_and_the_database_opens_again": "slow",
        "test_a_sweeping_and_a_deciding_process_work_side_by_side": "slow",
        "test_kill_9_during_inserts_then_rerun_completes_without_partial_or_duplicate": "slow",
        "test_kill_9_inside_checkpoints_never_leaves_a_database_lim_refuses": "slow",
    },
    "test_store_soak.py": {"*": "process tui slow"},
    "test_subspace.py": {},
    # 360 seeds a cell for n, 80 for delta: about 10 s, the paper's table stays in the loop
    "test_sweep_combined.py": {},
    "test_table1.py": {"*": "accuracy"},
    # the TUI: a cheap test of most modules stays in the fast tier
    "test_tui_app_fixes.py": {
        "*": "tui slow",
        "test_a_database_damaged_while_in_use_ends_with_one_line_not_a_traceback": "fast",
        "test_the_first_start_dialog_says_how_many_trials_and_how_long": "fast",
        "test_a_missing_folder_is_refused_before_create_is_offered": "fast",
    },
    "test_tui_board_coupled.py": {"*": "tui slow"},
    "test_tui_bulk.py": {
        "*": "tui slow", "test_b_decides_the_filter_after_a_modal_with_the_counts": "fast",
    },
    # issue 19: a pilot test per defect; the live screens with a real second process
    "test_tui_day.py": {
        "*": "tui slow",
        "test_live_screens_show_another_process_s_decisions": "process tui slow",
    },
    "test_tui_fair_compare.py": {"*": "tui slow", "test_set_names": "fast"},
    "test_tui_identify.py": {"*": "tui slow"},
    "test_tui_model_plots.py": {"*": "tui slow", "test_unknown_model_says_so": "fast"},
    "test_tui_model_residuals.py": {"*": "tui slow"},
    "test_tui_models.py": {
        "*": "tui slow",
        "test_a_merge_without_checks_gets_its_poles_from_its_matrices": "fast",
    },
    "test_tui_mpc.py": {
        "*": "tui slow",
        "test_report_path_refusals": "fast",
    },
    "test_tui_four_eyes.py": {"*": "tui slow"},
    "test_tui_review.py": {
        "*": "tui slow",
        "test_home_filters_and_counts": "fast",
    },
    "test_tui_review_fixes.py": {
        "*": "tui slow",
        "test_home_table_never_cuts_ids_and_seeds": "fast",
    },
    # the review session in plain Python, no app
    # lim-tui --serve in a real Chromium: a server, a lim-tui per tab, 15-25 s; tui so that
    # the lowest-versions run tests textual-serve's and Playwright's floors too
    "test_tui_serve.py": {
        "test_a_trial_reviewed_in_chromium_is_stored_and_the_plots_are_drawn":
            "browser process slow tui",
    },
    "test_tui_session.py": {},
    "test_tui_snapshots.py": {"*": "tui slow", "test_home": "fast", "test_error_screen": "fast"},
    # reads the TUI's source and classes, runs no app
    "test_tui_structure.py": {},
    "test_tui_sweep.py": {
        "*": "tui slow",
        "test_a_period_below_the_delay_is_warned_about_and_the_sweep_still_runs": "fast",
    },
    "test_typing_edges.py": {},
    "test_user_text.py": {"test_hostile_reviewer_names_do_not_break_lim_tui": "tui slow"},
}

#: Large parametrised corpora: every Nth case runs in the fast tier, all of them in the full.
SAMPLED: dict[tuple[str, str], int] = {
    ("test_bad_input_corpus.py", "test_bad_input_is_one_line_exit_2_and_stores_nothing"): 8,
    ("test_bad_input_store.py", "test_in_a_real_process_too"): 11,
}

#: ``fast`` in the table keeps one test of a slow module in the fast tier.
FAST = "fast"


def markers_of(module: str, function: str, case: int | None) -> set[str]:
    """The markers of one test.

    Parameters
    ----------
    module : str
        The test module's file name.
    function : str
        The test function's name.
    case : int or None
        The index of its parametrisation, ``None`` for a test without one.

    Returns
    -------
    set of str
        The registered markers the test carries.
    """
    table = MARKS.get(module, {})
    names = set(table.get("*", "").split())
    own = set(table.get(function, "").split())
    if FAST in own:
        names.discard("slow")
    names |= own - {FAST}
    every = SAMPLED.get((module, function))
    if every and case is not None and case % every:
        names.add("slow")
    return names


@pytest.hookimpl(tryfirst=True)  # before -m deselects by them
def pytest_collection_modifyitems(items):
    for item in items:
        indices = getattr(item, "callspec", None) and item.callspec.indices
        case = next(iter(indices.values())) if indices and len(indices) == 1 else None
        for name in sorted(markers_of(item.path.name, item.originalname, case)):
            item.add_marker(name)


# --------------------------------------------------------------- the snapshots' Textual

#: The Textual release the SVGs in tests/__snapshots__ were drawn with; another one lays
#: out a few cells differently, so there they are skipped, not failed.
PIN = Path(__file__).parent / "__snapshots__" / ".textual-version"  # a dot: syrupy skips it
SNAPSHOT_TEXTUAL = PIN.read_text().strip()


@pytest.fixture
def snap_compare(snap_compare, request):
    from importlib.metadata import version

    running = version("textual")
    if running != SNAPSHOT_TEXTUAL and not request.config.getoption("--snapshot-update"):
        pytest.skip(f"snapshots drawn with Textual {SNAPSHOT_TEXTUAL}, this is {running}: "
                    f"redraw with --snapshot-update and record it in "
                    f"tests/__snapshots__/.textual-version")
    return snap_compare


# --------------------------------------------------------------- an isolated database

@pytest.fixture(autouse=True)
def _isolated_default_db(tmp_path, monkeypatch):
    monkeypatch.setenv("LIM_DB", str(tmp_path / "default-lim.db"))



# --- seed blocks of the statistical tests (tests/blocks.py) ---------------------------------

def pytest_configure(config):
    import blocks

    try:
        blocks.rotation()
    except ValueError as exc:  # a bad LIM_TEST_BLOCK stops the run before any test
        raise pytest.UsageError(str(exc)) from None


def pytest_report_header(config):
    import blocks

    k = blocks.rotation()
    if k is not None:
        return [f"{blocks.ENV}={k}: statistical tests rotated to seed block {k} "
                f"(several blocks: {k}, {k + blocks.STRIDE}, ...)"]
    return []
