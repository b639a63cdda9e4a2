"""Mutation testing of one core module with the tests that cover it.

mutmut 3 mutates every file of ``[tool.mutmut] only_mutate`` and runs the
whole selected suite once to record which test reaches which function; on
this package that costs more than the budget of a module. This runs mutmut
on a scratch copy of the repository (``out/mutation/<module>/``) whose
``pyproject.toml`` mutates only MODULE and selects only the test files that
exercise it (``TESTS`` below, or ``--tests``), so one module fits in minutes.

    python tools/mutation.py bikebot_drake/sensors.py [--max-children 1]

prints mutmut's results and one line ``MODULE: killed K / N (P %), survived S,
no tests T, timeout O``. Not in CI (slow). ``make mutation MODULE=...`` runs it.
"""

from __future__ import annotations

import argparse
import fnmatch
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# The test files that exercise each module quickly (seconds, not minutes). The
# closed-loop tests (test_gyro_controller.py and the like) are left out: each
# mutant would rerun minutes of simulation. A score measured with this
# selection is therefore a lower bound on what the whole suite kills.
TESTS: dict[str, list[str]] = {
    "bikebot_drake/sensors.py": ["tests/test_sensors.py", "tests/test_mutants_sensors.py"],
    "bikebot_drake/controllers/supervisor.py": [
        "tests/test_mutants_supervisor.py",
        "tests/test_compile_laws.py::test_compiled_supervisor_step_equals_step",
        "tests/test_compile_laws.py::test_supervisor_samples_fall_back_to_the_generic_path",
    ],
    "bikebot_drake/controllers/gyro_laws.py": [
        "tests/test_gyro_laws.py",
        "tests/test_independent_references.py",
        "tests/test_mutants_gyro_laws.py",
    ],
    "bikebot_drake/controllers/law.py": ["tests/test_mutants_law.py", "tests/test_mutants_eic.py"],
    "bikebot_drake/trajectories/library.py": [
        "tests/test_trajectories.py",
        "tests/test_mutants_trajectories.py",
        "tests/test_compile.py",
    ],
    "bikebot_drake/trajectories/source.py": [
        "tests/test_trajectories.py",
        "tests/test_mutants_source.py",
        "tests/test_compile.py",
    ],
    "bikebot_drake/trajectories/progress.py": [
        "tests/test_mutants_progress.py",
        "tests/test_path_following.py::test_time_scaled_is_the_chain_rule_of_a_circle_on_a_warped_clock",
        "tests/test_path_following.py::test_cascade_derivatives_are_the_derivatives_of_its_flow",
        "tests/test_path_following.py::test_target_is_below_one_exactly_when_the_criterion_fires",
        "tests/test_path_following.py::test_cross_track_error_ignores_the_along_track_part",
    ],
    "bikebot_drake/plant/equations.py": [
        "tests/test_equations.py",
        "tests/test_lagrangian.py",
        "tests/test_plant.py",
        "tests/test_equations_doc.py",
        "tests/test_mutants_equations.py",
    ],
    "bikebot_drake/plant/model.py": [
        "tests/test_plant.py",
        "tests/test_compile.py",
        "tests/test_whipple_compile.py",
        "tests/test_mutants_model.py",
    ],
    "bikebot_drake/controllers/gyro.py": [
        "tests/test_mutants_gyro.py",
        "tests/test_gyro_controller.py::test_cbar_keeps_lemma_1_at_every_step_where_any_admissible_pivot_rate_can",
    ],
    "bikebot_drake/controllers/steer_servo.py": [
        "tests/test_mutants_steer_servo.py",
        "tests/test_whipple_compile.py::test_compiled_servo_law_agrees_with_the_generic_law",
        "tests/test_whipple_control.py::test_steer_inertia_is_meijaards_M_deltadelta",
    ],
    "bikebot_drake/analysis/switching_speeds.py": [
        "tests/test_switching_criteria.py",
        "tests/test_mutants_switching_speeds.py",
    ],
    "bikebot_drake/controllers/eic_laws.py": [
        "tests/test_bem_derivatives.py",
        "tests/test_independent_references.py",
        "tests/test_compile.py",
        "tests/test_mutants_eic_laws.py",
    ],
    "bikebot_drake/controllers/eic.py": ["tests/test_mutants_eic.py"],
    "bikebot_drake/loop/integrator.py": ["tests/test_mutants_integrator.py"],
    "bikebot_drake/loop/run.py": ["tests/test_mutants_run.py"],
    "bikebot_drake/loop/build.py": ["tests/test_mutants_build.py"],
    "bikebot_drake/analysis/roa.py": [
        "tests/test_mutants_roa.py",
        "tests/test_roa_criterion.py",
        "tests/test_roa.py::test_sweep_calls_the_diagrams_law",
        "tests/test_roa.py::test_batch_step_splits_at_the_stop_as_the_plant_moves",
        "tests/test_roa.py::test_eic_region_is_mirror_symmetric_and_holds_the_origin",
    ],
    # test_linearize.py without its `bikebot eigs` command test (75 s: a sweep of every loop)
    "bikebot_drake/analysis/linearization.py": [
        "tests/test_mutants_linearization.py",
        "tests/test_linearize.py::test_linearize_equals_central_differences_of_the_same_loop",
        "tests/test_linearize.py::test_closed_loop_is_plant_plus_input_matrix_times_gain",
        "tests/test_linearize.py::test_along_track_eigenvalues_are_the_designed_cubic",
        "tests/test_linearize.py::test_cbar_without_dead_band_is_the_two_designed_polynomials_side_by_side",
        "tests/test_linearize.py::test_cbar_with_dead_band_linearizes_exactly_as_c",
        "tests/test_linearize.py::test_standstill_open_loop_roll_eigenvalues_are_the_inverted_pendulum",
        "tests/test_linearize.py::test_upright_regulation_modes_follow_from_lemma_2",
        "tests/test_linearize.py::test_upright_regulation_at_100_hz_unit_gains_unstable_hold_lag_pumps_prediction_cures",
        "tests/test_linearize.py::test_sampled_loop_matches_the_nonlinear_one_step_map",
        "tests/test_linearize.py::test_sampled_eigenvalues_tend_to_continuous_as_the_period_shrinks",
        "tests/test_linearize.py::test_loop_actuation_equals_gyro_balancer_controller",
        "tests/test_linearize.py::test_bad_linearization_input_raises_naming_it",
        "tests/test_linearize.py::test_linearize_cli_json_round_trip",
        "tests/test_linearize.py::test_linearization_record_of_the_standstill",
    ],
    # the eigs tests of test_linearize.py without the `bikebot eigs` command test (75 s)
    "bikebot_drake/analysis/eigs.py": [
        "tests/test_mutants_eigs.py",
        "tests/test_linearize.py::test_linear_range_scales_and_names_the_binding_limit",
        "tests/test_linearize.py::test_bad_speed_ranges_raise",
        "tests/test_linearize.py::test_speed_range_includes_its_end",
        "tests/test_linearize.py::test_linearization_record_of_the_standstill",
        "tests/test_linearize.py::test_sweep_skips_steering_loops_below_v_min",
        "tests/test_linearize.py::test_bad_cli_input_exits_2_with_one_line",
        "tests/test_linearize.py::test_linearize_cli_json_round_trip",
    ],
    "bikebot_drake/loop/faults.py": [
        "tests/test_mutants_faults.py",
        "tests/test_distributed.py::test_the_fault_systems_act_as_named",
    ],
    "bikebot_drake/controllers/supervisor_compiled.py": [
        "tests/test_mutants_supervisor_compiled.py",
        "tests/test_compile_laws.py::test_compiled_supervisor_step_equals_step",
        "tests/test_compile_laws.py::test_supervisor_samples_fall_back_to_the_generic_path",
    ],
    "bikebot_drake/controllers/gyro_compiled.py": [
        "tests/test_mutants_gyro_compiled.py",
        "tests/test_compile_laws.py::test_compiled_gyro_control_agrees_with_control",
        "tests/test_compile_laws.py::test_gyro_law_samples_run_compiled_and_match_the_generic_path",
        "tests/test_compile_laws.py::test_non_finite_batched_and_autodiff_inputs_take_the_generic_path",
    ],
    "bikebot_drake/controllers/eic_compiled.py": [
        "tests/test_mutants_eic_compiled.py",
        "tests/test_compile.py::test_compiled_eic_law_agrees_with_eic_control",
        "tests/test_compile.py::test_compiled_bem_residual_and_newton_agree",
        "tests/test_compile.py::test_eic_law_float_path_matches_the_generic_path_and_keeps_its_errors",
    ],
    # the CLI's exit paths: in-process main([...]) only (a subprocess per mutant is too slow);
    # test_cli_exit_status.py's completed and fallen commands run figures and clusters: left out
    "bikebot_drake/cli/__init__.py": [
        "tests/test_mutants_cli.py",
        "tests/test_cli_exit_status.py::test_every_command_is_in_the_tables",
        "tests/test_cli_exit_status.py::test_bad_input_exits_2_with_one_line",
        "tests/test_cli_exit_status.py::test_ctrl_c_in_any_command_exits_130_with_one_line",
        "tests/test_cli.py::test_main_exits_2_with_one_line_naming_the_key",
    ],
    "bikebot_drake/cli/simulate.py": [
        "tests/test_mutants_cli_simulate.py",
        "tests/test_cli_exit_status.py::test_bad_input_exits_2_with_one_line",
        "tests/test_cli.py::test_main_exits_2_with_one_line_naming_the_key",
        "tests/test_cli.py::test_simulate_help_lists_out_and_no_positional",
    ],
    "bikebot_drake/plant/bikebot.py": [
        "tests/test_plant.py",
        "tests/test_mutants_model.py",
        "tests/test_mutants_bikebot.py",
        "tests/test_compile.py::test_compiled_disturbed_plant_agrees_with_the_equations",
        "tests/test_compile.py::test_disturbed_plant_system_reads_both_inputs",
    ],
    # test_whipple.py without its sympy re-derivation (minutes), its CLI and sweep runs and the
    # eigenvalue and bisection tests (seconds each, for each of the ~850 mutants)
    "bikebot_drake/plant/whipple.py": [
        "tests/test_mutants_whipple.py",
        "tests/test_whipple_compile.py",
        "tests/test_whipple.py::test_benchmark_matrices_match_published",
        "tests/test_whipple.py::test_jacobian_matches_drake_taylor_approximation",
        "tests/test_whipple.py::test_plant_system_properties",
        "tests/test_whipple.py::test_batched_matches_scalar",
        "tests/test_whipple.py::test_flywheel_roll_torque_sign",
        "tests/test_whipple.py::test_bikebot_mapping_keeps_table_1_totals",
        "tests/test_whipple.py::test_kinematic_limit_lean_row",
    ],
    "bikebot_drake/rider/eic_compiled.py": [
        "tests/test_mutants_rider_eic_compiled.py",
        "tests/test_compile_laws.py::test_compiled_rider_eic_agrees_with_rider_eic_control",
        "tests/test_compile_laws.py::test_rider_law_samples_run_compiled_and_keep_the_generic_errors",
    ],
    "bikebot_drake/rider/trunk.py": [
        "tests/test_rider_trunk.py",
        "tests/test_mutants_rider_trunk.py",
        "tests/test_rider_cli.py::test_rider_cli_bad_trunk_series",
        "tests/test_mutants_cli_simulate.py::test_a_trunk_series_loads_from_its_csv",
    ],
    "bikebot_drake/rider/equations.py": [
        "tests/test_mutants_rider_equations.py",
        "tests/test_rider_stops.py",
        "tests/test_independent_references.py",
        "tests/test_rider_equations.py::test_vanishing_trunk_mass_gives_bikebot_plant_roll_equation",
        "tests/test_rider_equations.py::test_energy_function_is_the_lagrangian_energy_at_standstill",
        "tests/test_rider_equations.py::test_passive_double_pendulum_conserves_energy_to_integrator_tolerance",
        "tests/test_rider_equations.py::test_rider_plant_converts_and_has_no_feedthrough",
        "tests/test_rider_equations.py::test_batched_dynamics_match_single_samples",
        "tests/test_rider_equations.py::test_unphysical_rider_is_refused",
    ],
    # test_rider_equations.py without its sympy Lagrangian fixture's tests
    "bikebot_drake/rider/plant.py": [
        "tests/test_rider_equations.py::test_vanishing_trunk_mass_gives_bikebot_plant_roll_equation",
        "tests/test_rider_equations.py::test_passive_double_pendulum_conserves_energy_to_integrator_tolerance",
        "tests/test_rider_equations.py::test_rider_plant_converts_and_has_no_feedthrough",
        "tests/test_rider_equations.py::test_batched_dynamics_match_single_samples",
        "tests/test_rider_equations.py::test_unphysical_rider_is_refused",
    ],
    "bikebot_drake/sweeps/store.py": [
        "tests/test_mutants_store.py",
        "tests/test_distributed.py::test_a_misshapen_item_is_recomputed_with_a_note",
        "tests/test_distributed.py::test_the_store_keys_on_the_whole_config_and_the_model_version",
    ],
    # the engine against a stand-in `distributed` module: a real LocalCluster per mutant is
    # too slow; test_distributed.py's cluster tests stay in the full suite
    "bikebot_drake/sweeps/engine.py": ["tests/test_mutants_engine.py"],
    # test_sos.py without its `roa --sos` run (slow), its CLI and figure tests; test_sos_cli.py's
    # command runs (3-14 s each) left out
    "bikebot_drake/analysis/sos.py": [
        "tests/test_mutants_sos.py",
        "tests/test_sos_eic.py",
        "tests/test_sos.py::test_level_step_finds_the_known_interval",
        "tests/test_sos.py::test_alternation_keeps_the_van_der_pol_certificate_and_it_holds",
        "tests/test_sos.py::test_bound_on_set_is_an_upper_bound_close_to_the_sampled_maximum",
        "tests/test_sos.py::test_samples_lie_in_the_ellipsoid",
        "tests/test_sos.py::test_interval_operations_enclose_every_point_value",
        "tests/test_sos.py::test_taylor_polynomials_are_the_series_by_hand",
        "tests/test_sos.py::test_remainder_bound_bounds_the_true_field_and_is_not_vacuous",
        "tests/test_sos.py::test_remainder_refuses_a_branch_undecided_on_the_box",
        "tests/test_sos.py::test_rigorous_certificate_of_the_damped_pendulum_holds_for_the_true_field",
        "tests/test_sos.py::test_scenario_level_stops_at_the_first_failure_and_bounds_the_rest",
        "tests/test_sos.py::test_gyro_law_taylor_model_agrees_with_the_float_loop_and_its_remainder_holds",
        "tests/test_sos.py::test_remainder_bound_of_sine_is_the_lagrange_bound_by_hand",
        "tests/test_sos.py::test_rate_field_is_the_lyapunov_rate_and_zero_at_the_gyro_orbits_turning_points",
    ],
    # test_rider_eic.py without its closed-loop runs on the "8" (3 s simulated each)
    "bikebot_drake/rider/eic.py": [
        "tests/test_mutants_rider_eic.py",
        "tests/test_rider_eic.py::test_bem_roots_satisfy_eq_9",
        "tests/test_rider_eic.py::test_bem_matches_riderless_bem_when_the_trunk_vanishes",
        "tests/test_rider_eic.py::test_relaxed_trunk_in_a_steady_turn_leans_with_the_apparent_gravity",
        "tests/test_rider_eic.py::test_infeasible_bem_raises_a_clear_error",
        "tests/test_rider_eic.py::test_bem_rejects_nan",
        "tests/test_rider_eic.py::test_internal_law_makes_q_accel_equal_v_int",
        "tests/test_rider_eic.py::test_directional_derivatives_vanish_on_a_steady_turn_and_not_off_it",
        "tests/test_rider_eic.py::test_controller_law_bad_input",
        "tests/test_rider_eic.py::test_controller_refuses_a_heavy_rider_and_a_bad_mode",
        "tests/test_bem_derivatives.py::test_rider_exact_derivatives_equal_extrapolated_central_differences",
        "tests/test_compile_laws.py::test_rider_law_samples_run_compiled_and_keep_the_generic_errors",
    ],
    # no simulation: run and the figure are stubbed (the closed loops are test_rider_eic.py's)
    "bikebot_drake/rider/scenarios.py": ["tests/test_mutants_rider_scenarios.py"],
    # the derivation from a cold cache (split and equations_of_motion are memoized and not
    # mutated: mutmut skips decorated functions); about 2.5 s of sympy a mutant
    "bikebot_drake/rider/derivation.py": ["tests/test_mutants_rider_derivation.py"],
    # the code generation on a small stand-in for Kane's equations (derive is memoized, so
    # not mutated); the full regeneration, test_whipple.py's slow test, is left out (7 s a mutant)
    "bikebot_drake/plant/whipple_derivation.py": ["tests/test_mutants_whipple_derivation.py"],
    # test_whipple.py without its sympy re-derivation and its `bikebot eigs` command test
    "bikebot_drake/analysis/whipple_eigs.py": [
        "tests/test_mutants_whipple_eigs.py",
        "tests/test_whipple.py::test_benchmark_matrices_match_published",
        "tests/test_whipple.py::test_eigenvalues_match_table_2",
        "tests/test_whipple.py::test_weave_and_capsize_speeds",
        "tests/test_whipple.py::test_jacobian_matches_drake_taylor_approximation",
        "tests/test_whipple.py::test_kinematic_limit_lean_row",
        "tests/test_whipple.py::test_eigen_sweep_json",
    ],
    # the Drake runs stood in for by a known classification, but one real row
    "bikebot_drake/analysis/whipple_roa.py": ["tests/test_mutants_whipple_roa.py"],
    # test_sos_gyro.py without its certificate run (a minute)
    "bikebot_drake/analysis/sos_gyro.py": [
        "tests/test_mutants_sos_gyro.py",
        "tests/test_sos_gyro.py::test_face_minimum_of_the_unit_sphere_function_is_one",
        "tests/test_sos_gyro.py::test_annulus_margin_of_a_linear_field_matches_the_hand_value",
        "tests/test_sos_gyro.py::test_box_coordinates_are_the_fields_own",
    ],
    # the kernel's own functions and the generated module of BIKEBOT_COMPILE=python run as
    # Python there, numba stood in for by an exec of the text: no mutant recompiles the
    # kernel (test_compile_batch.py's numba runs stay in the full suite)
    "bikebot_drake/analysis/roa_compiled.py": ["tests/test_mutants_roa_compiled.py"],
    # test_theorem1.py without its three closed-loop runs (a 12 s circle each)
    "bikebot_drake/analysis/theorem1.py": [
        "tests/test_mutants_theorem1.py",
        "tests/test_theorem1.py::test_lyapunov_matrix_against_the_kronecker_solve_and_the_integral",
        "tests/test_theorem1.py::test_b1_inequality_holds_at_random_states",
        "tests/test_theorem1.py::test_error_bound_holds_on_a_simulated_perturbed_system",
        "tests/test_theorem1.py::test_fit_k_covers_every_sample_and_beats_a_brute_force_grid",
        "tests/test_theorem1.py::test_impulse_l1_norm_against_closed_forms",
        "tests/test_theorem1.py::test_eq27_reading_by_integrating_the_roll_law",
        "tests/test_theorem1.py::test_free_response_sup_is_a_decreasing_envelope",
        "tests/test_theorem1.py::test_linearized_cbar_with_no_dead_band_has_the_designed_poles_yet_a_larger_steering_gain",
    ],
    "bikebot_drake/analysis/handover.py": [
        "tests/test_mutants_handover.py",
        "tests/test_handover.py",
        "tests/test_coverage_gaps.py::test_the_study_runs_each_gyro_handover_through_the_region_criterion",
    ],
    # without test_sos_cli.py's two tests that run whole studies with figures (9 and 17 s each
    # on the loaded machine, for every mutant of run_roa_study): test_mutants_roa_study.py
    # checks the same store and certificate fields through a stand-in engine
    "bikebot_drake/analysis/roa_study.py": [
        "tests/test_mutants_roa_study.py",
        "tests/test_sos_cli.py::test_bad_sos_options_exit_2_naming_the_option",
        "tests/test_sos_cli.py::test_the_remainder_settings_reach_the_certificate",
        "tests/test_sos_cli.py::test_fitted_model_is_labelled_not_a_certificate",
        "tests/test_roa.py::test_bad_input_exits_nonzero_with_one_line",
        "tests/test_roa.py::test_parse_speeds_includes_the_stop",
        "tests/test_switching_criteria.py::test_roa_json_keeps_the_speeds_and_adds_the_criteria_used",
    ],
    # test_full_state.py without sos_ceiling's two tests (another module's)
    "bikebot_drake/analysis/full_state.py": [
        "tests/test_mutants_full_state.py",
        "tests/test_full_state.py::test_zero_failure_eps_is_the_binomial_tail_at_zero",
        "tests/test_full_state.py::test_a_loop_that_always_recovers_gives_the_top_in_one_level",
        "tests/test_full_state.py::test_a_loop_failing_outside_a_box_is_resolved_below_it",
        "tests/test_full_state.py::test_the_true_loop_recovers_near_the_upright_and_not_past_the_fall_angle",
        "tests/test_full_state.py::test_the_same_seed_gives_the_same_search_and_another_seed_other_states",
        "tests/test_full_state.py::test_the_statement_holds_over_many_seeds",
        "tests/test_full_state.py::test_the_certificate_shapes_sample_inside_their_sets",
        "tests/test_full_state.py::test_bad_arguments_give_one_line_naming_the_field_and_value",
        "tests/test_full_state.py::test_bad_shapes_and_bound_inputs_are_refused",
        "tests/test_full_state.py::test_bad_options_exit_2_naming_the_option",
        "tests/test_full_state.py::test_roa_writes_the_full_state_keys_and_resumes_them",
        "tests/test_full_state.py::test_states_past_the_stops_are_not_drawn",
        "tests/test_full_state.py::test_the_study_refuses_the_certificates_shape_without_a_certificate",
    ],
    "bikebot_drake/analysis/reach.py": ["tests/test_mutants_reach.py", "tests/test_reach.py"],
    # the generated equations against derive()'s trees (derive is memoized: run once, in mutmut's
    # stats run, before the forks); test_whipple.py's tests of the plant built on it are whipple.py's
    "bikebot_drake/plant/whipple_generated.py": ["tests/test_mutants_whipple_generated.py"],
}

# Function groups of a module too big for one run (mutmut name globs), run with ``--group G``: only
# that group's mutants, by name, in the module's scratch, and the score line over them alone.
# analysis/sos.py: docs/testing.md (Scores) lists each group's functions and why they are grouped.
_SOS = "bikebot_drake.analysis.sos.x"
GROUPS: dict[str, dict[str, list[str]]] = {
    "bikebot_drake/analysis/sos.py": {
        # B, the small SDPs
        "B": [
            f"{_SOS}_{name}__mutmut_*"
            for name in [
                "_feasible",
                "certify_region",
                "known_case_rho",
                "_solver",
                "_quadratic",
                "_vdot",
                "level_of_V",
                "multiplier_step",
                "bound_on_set",
            ]
        ],
        # C, the rigorous certificate's steps
        "C": [
            f"{_SOS}_{name}__mutmut_*"
            for name in [
                "rigorous_margin_step",
                "_check_margin_options",
                "rigorous_level",
                "interval_bem_root",
                "_bem_root_on_jets",
                "eic_line_field",
            ]
        ],
        # D, the V steps, the certificates and the loop models
        "D": [
            f"{_SOS}_{name}__mutmut_*"
            for name in [
                "reshape_V",
                "optimise_quadratic_V",
                "rigorous_optimise_V",
                "rigorous_eic_certificate",
                "certify_item",
                "scenario_level",
                "gyro_standstill_field",
                "_gyro_model",
                "_eic_model",
                "_loop_field",
                "_plant_states",
            ]
        ],
    },
}

COPY = ["bikebot_drake", "tests", "docs", "notebooks", "diagrams", "benchmarks", "README.md", "Makefile"]


def _scratch(module: str, tests: list[str]) -> Path:
    slug = re.sub(r"[^A-Za-z0-9]+", "_", module.removesuffix(".py"))
    work = ROOT / "out" / "mutation" / slug
    work.mkdir(parents=True, exist_ok=True)
    for name in COPY:
        src, dst = ROOT / name, work / name
        if dst.is_dir():
            shutil.rmtree(dst)
        if src.is_dir():
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        elif src.exists():
            shutil.copy2(src, dst)
    text = (ROOT / "pyproject.toml").read_text()
    block = (
        "[tool.mutmut]\n"
        'source_paths = ["bikebot_drake/"]\n'
        f'only_mutate = ["{module}"]\n'
        'mutants_dir = "mutants"\n'
        f"also_copy = {COPY[2:]!r}\n".replace("'", '"')
        + 'pytest_add_cli_args = ["-p", "no:cacheprovider", "-q"]\n'
        + f"pytest_add_cli_args_test_selection = {tests!r}\n".replace("'", '"')
    )
    text = re.sub(r"\[tool\.mutmut\]\n(?:(?!\n\[).)*", block, text, count=1, flags=re.S)
    (work / "pyproject.toml").write_text(text)
    return work


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("module", help="a file under bikebot_drake/, e.g. bikebot_drake/sensors.py")
    parser.add_argument("--tests", nargs="+", help="test files (default: TESTS[module])")
    parser.add_argument("--max-children", type=int, default=1, help="mutmut workers (default 1)")
    parser.add_argument("--group", help="only this function group of the module (GROUPS), e.g. D")
    parser.add_argument("--mutants", nargs="+", help="only these mutant names or globs (e.g. survivors)")
    args = parser.parse_args(argv)
    module = args.module
    if not (ROOT / module).is_file() or not module.endswith(".py"):
        parser.exit(2, f"error: module: {module!r} is not a .py file of the repository\n")
    tests = args.tests or TESTS.get(module)
    if not tests:
        parser.exit(2, f"error: --tests: none given and no default for module {module!r}\n")
    groups = GROUPS.get(module, {})
    if args.group is not None and args.group not in groups:
        parser.exit(
            2, f"error: --group: {args.group!r} is not a group of {module!r} ({sorted(groups) or 'none'})\n"
        )
    scope = groups[args.group] if args.group is not None else None
    tests = [t for t in tests if (ROOT / t.split("::")[0]).exists()]  # a file or a test node id
    work = _scratch(module, tests)
    mutmut = Path(sys.executable).with_name("mutmut")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"MPLBACKEND": "Agg"}
    names = args.mutants or scope or []
    run = subprocess.run(
        [str(mutmut), "run", "--max-children", str(args.max_children), *names], cwd=work, env=env
    )
    if run.returncode != 0:
        return run.returncode
    res = subprocess.run(
        [str(mutmut), "results", "--all", "true"], cwd=work, env=env, capture_output=True, text=True
    )
    lines = [ln.strip() for ln in res.stdout.splitlines() if ":" in ln]
    if scope is not None:  # the score over the group's mutants only
        lines = [ln for ln in lines if any(fnmatch.fnmatchcase(ln.rsplit(":", 1)[0], g) for g in scope)]
    status = [ln.rsplit(":", 1)[1].strip() for ln in lines]
    n = len(status)
    killed = status.count("killed")
    surv = [ln for ln in lines if ln.endswith("survived")]
    print("\n".join(surv))
    what = module if args.group is None else f"{module} group {args.group}"
    print(
        f"{what}: killed {killed} / {n} ({100 * killed / max(n, 1):.0f} %), survived {len(surv)}, "
        f"no tests {status.count('no tests')}, timeout {status.count('timeout')}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
