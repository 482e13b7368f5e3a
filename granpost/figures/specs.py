"""The thesis's figures as data: one :data:`SPECS` entry per figure, with its caption.

This module imports no plotting library: the workflow reads the figure names and
captions from here (the report's captions are written from :data:`SPECS` by
:func:`write_captions`), and :mod:`granpost.figures.draw` draws them.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["SPECS", "caption_text", "write_captions", "figure_number"]

#: inputs: "main" = thermal-walls-300 on the thesis grid; "elastic", "equal", "q010";
#: "vibrated" = vibrated-box-400 on 19 x 19 x 1 cells;
#: "large" = thermal-walls-4800; "few" = few-discs-12; "equal_long" = equal for 1000 time units (snapshots only); "grids" = GRIDS_RUN on 3..18 cells;
#: "dt" = DT_RUN coarse-grained every k-th snapshot; "run_main"/"run_few"/"run_equal_long" = run files
#: the thesis's systems of the balance figures (4.12-4.20: walls T1 = T2 = 1, q = 0) and of the
#: pressure and viscosity figures (4.25-4.31: T1 = T2 = 1, q = 0.01), as the workflow's run names
DT_RUN = "equal_elastic"
#: the periodic elastic system of fig_4_31_b, coarse-grained on the grids `gk_grids`
GK_RUN = "periodic"
GRIDS_RUN = "equal"
_BAL = "the thesis's system of 4.12-4.20: thermal walls T1 = T2 = 1, q = 0 (run equal_elastic)"
_EQ = "thermal walls T1 = T2 = 1, q = 0.01 (run equal)"

SPECS: dict[str, dict] = {
    "fig_2_4": dict(kind="exact_crossing", inputs=[], split=2,
                    caption="Portion of a disc while it passes from one cell to another (split between two cells only)."),
    "fig_2_6": dict(kind="exact_crossing", inputs=[], split=4,
                    caption="Portion of a disc while it passes from one cell to another (split among four cells)."),
    "fig_2_9": dict(kind="exact_single", inputs=[],
                    caption="Change of the density as a disc passes between cells without collisions: "
                            "f_rho = d(delta I)/dt and g_rho = delta v.H coincide (R = V = delta = 1)."),
    "fig_2_11": dict(kind="exact_two_disc", inputs=[],
                     caption="Evolution of the momentum in a cell through a collision of discs in different cells "
                             "(R = V = delta = 1, alpha = 0.7): f_p = g_p for every interval length."),
    "fig_4_1": dict(kind="snapshot", inputs=["run_main"], grid="main",
                    caption="A 2D system of 300 discs in a semi-periodic box; dotted lines: the measurement cells; "
                            "circles: the discs' outlines, dots: their centres."),
    "fig_4_2": dict(kind="com", inputs=["main"],
                    caption="Centre of mass at different times: (a) point particles (4.5), (b) discs with a mass "
                            "density (4.6); x (periodic) and y (between the walls): the point x jumps when a disc crosses the "
                            "periodic wall."),
    "fig_4_3": dict(kind="cell_series", inputs=["main"], var="mass",
                    caption="Mass in a cell over time, (a) a cell at mid height y = Ly/2, (b) a cell near the top wall; "
                            "dashed: M_Δ, the mass of the cell at the density of a triangular packing, the most "
                            "it can hold (1.279 on 19 x 19 cells)."),
    "fig_4_4": dict(kind="profile_stats", inputs=["main"], var="mass",
                    caption="Statistics of the mass per cell: (a) time mean, (b) standard deviation; bars span the "
                            "minimum and maximum over the cells at one height."),
    "fig_4_5": dict(kind="cell_series", inputs=["main"], var="momentum", component="x",
                    caption="x momentum in a cell over time: (a) central cell, (b) upper cell."),
    "fig_4_6": dict(kind="profile_stats", inputs=["main"], var="momentum", component="x",
                    caption="Statistics of the x momentum per cell: (a) time mean, (b) standard deviation."),
    "fig_4_7": dict(kind="cell_series", inputs=["main"], var="momentum", component="y",
                    caption="y momentum in a cell over time: (a) central cell, (b) upper cell."),
    "fig_4_8": dict(kind="profile_stats", inputs=["main"], var="momentum", component="y",
                    caption="Statistics of the y momentum per cell: (a) time mean, (b) standard deviation."),
    "fig_4_9": dict(kind="quiver", inputs=["main"], var=["momentum", "velocity"],
                    titles=["(a) time-mean momentum", "(b) time-mean velocity"],
                    caption="Time-mean fields per cell: (a) momentum, (b) velocity."),
    "fig_4_10": dict(kind="cell_series", inputs=["main"], var="kinetic_energy",
                     caption="Kinetic energy in a cell over time: (a) central cell, (b) upper cell."),
    "fig_4_11": dict(kind="profile_stats", inputs=["main"], var="kinetic_energy",
                     caption="Statistics of the energy per cell: (a) time mean, (b) standard deviation."),
    "fig_4_12": dict(kind="balance_error_series", inputs=["equal_elastic"], balance="mass",
                     caption="Error of the mass balance at different times in a cell at mid height: the change of the "
                             "mass and the flux term, Euler's (the thesis's) and the exact free-flight one, and their "
                             "differences below (the exact one at round-off); " + _BAL + "."),
    "fig_4_13": dict(kind="error_dt", inputs=["dt"], balance="mass",
                     caption="Errors of the mass balance against the interval dt, averaged over every cell: Er, "
                             "|Er2| and ECM of the Euler estimator (the thesis's; its list of figures calls this "
                             "one 'mass balance term by term', its text describes Er ~ dt) and Er of the exact one; "
                             "the legend gives the fitted slopes. ECM grows like dt, not dt^2 as the thesis says: "
                             "Euler's error comes from discs crossing a cell face within an interval, each an O(1) "
                             "error with a chance ~ dt, so its mean square is ~ dt too; " + _BAL + "."),
    "fig_4_14": dict(kind="balance_terms", inputs=["equal_elastic"], balance="momentum", component="x", row="mid",
                     caption="x-momentum balance term by term, cell at mid height; " + _BAL + "."),
    "fig_4_15": dict(kind="balance_terms", inputs=["equal_elastic"], balance="momentum", component="y", row="mid",
                     caption="y-momentum balance term by term, cell at mid height; " + _BAL + "."),
    "fig_4_16": dict(kind="balance_terms", inputs=["equal_elastic"], balance="momentum", component="y", row="bottom",
                     caption="y-momentum balance term by term, cell next to the bottom thermal wall; " + _BAL + "."),
    "fig_4_17": dict(kind="error_dt", inputs=["dt"], balance="momentum",
                     caption="Error of the momentum balance, averaged over every cell, against the interval dt: "
                             "Euler (the thesis's, ~dt) and exact (round-off), (a) x momentum, (b) y momentum; "
                             + _BAL + "."),
    "fig_4_18": dict(kind="balance_terms", inputs=["equal_elastic"], balance="energy", row="mid",
                     caption="Terms of the energy balance in a cell at mid height; " + _BAL + "."),
    "fig_4_19": dict(kind="balance_terms", inputs=["equal_elastic"], balance="energy", row="bottom",
                     caption="Terms of the energy balance in a cell next to the bottom wall; " + _BAL + "."),
    "fig_4_20": dict(kind="error_dt", inputs=["dt"], balance="energy",
                     caption="Error of the energy balance against dt, averaged over every cell; " + _BAL + "."),
    "fig_4_21": dict(kind="temperature_profile", inputs=["equal_elastic", "elastic"],
                     titles=["(a) walls T1 = T2 = 1", "(b) walls T1 = 1, T2 = 5"],
                     caption="Granular temperature for two systems with elastic collisions, q = 0; bottom and top "
                             "walls at T1 and T2: (a) T1 = T2 = 1, (b) T1 = 1, T2 = 5; dotted: the linear profile "
                             "between the wall temperatures."),
    "fig_4_22": dict(kind="temperature_profile", inputs=["large"], titles=["walls T1 = 1, T2 = 5; 80 x 80, 4800 discs"],
                     row_error=True,
                     caption="Time-mean temperatures T(1) and T(2) per cell against height in the larger system, "
                             "80 x 80 diameters, 4800 discs between thermal walls T1 = 1 (bottom) and T2 = 5 (top), "
                             "q = 0, on the same 19 x 19 cells as 4.21; bars: the spread over the cells of a row, "
                             "and the largest error of a row's mean (its cells' spread over sqrt(19)) in the panel; "
                             "dotted: the linear profile between the wall temperatures. With some thirteen discs "
                             "per cell the two definitions nearly agree, unlike in 4.21 where a cell holds about one."),
    "fig_4_23": dict(kind="temperature_profile", inputs=["equal", "q010"], titles=["q = 0.01", "q = 0.1"],
                     caption="Temperature per cell in systems of the same size with different inelasticities, both "
                             "between thermal walls at T1 = T2 = 1: q = 0.01 and q = 0.1."),
    "fig_4_24": dict(kind="quiver", inputs=["main"], var=["T2", "heat_flux_kinetic", "heat_flux_total"],
                     titles=["(a) temperature T⁽²⁾", "(b) kinetic heat flux (3.15)", "(b') total (granpost)"],
                     caption="Heat flux: (a) local temperature, for reference; (b) the thesis's heat flux per cell, "
                             "the kinetic part (3.15), and beside it (b') granpost's total, kinetic about the mean "
                             "flow + line-of-centres collisional, which carries most of it at this density."),
    "fig_4_25": dict(kind="pressure_grids", inputs=["grids"],
                     caption="Time-mean P_xx per cell for different cell sizes (3 x 3 to 18 x 18) in one simulation, "
                             "kinetic + collisional with the thesis's definition (3.13) and with the line-of-centres "
                             "stress (granpost); " + _EQ + "."),
    "fig_4_26": dict(kind="pressure_components", inputs=["equal"],
                     caption="Time-mean P_kin and P_col per cell, components (a) xx, (b) xy, (c) yx, (d) yy; P_col "
                             "with the thesis's definition and with the line-of-centres stress (granpost); " + _EQ + "."),
    "fig_4_27": dict(kind="eos", inputs=["equal"],
                     caption="Numerical pressure against theory: (a) scalar pressure against n T2, (b) p/(n T2) against "
                             "Henderson's H(phi). The thesis's collisional pressure misses it; the line-of-centres "
                             "stress (granpost) recovers it; " + _EQ + "."),
    "fig_4_28": dict(kind="eta_profile", inputs=["equal"], var=["eta_d1", "eta_d2"],
                     caption="eta_D1 and eta_D2 from the time-mean total pressure tensor; " + _EQ + "."),
    "fig_4_29": dict(kind="eta_profile", inputs=["equal"], var=["eta_gk_biased"],
                     caption="eta_GK with the thesis's biased estimator (3.28), thesis and line-of-centres stress; " + _EQ + "."),
    "fig_4_30": dict(kind="eta_profile", inputs=["equal"], var=["eta_gk_unbiased", "eta_gk_covariance"],
                     caption="eta_GK with the thesis's unbiased estimator (3.27) and, beside it, the mean-subtracted "
                             "covariance (granpost), thesis and line-of-centres stress; " + _EQ + "."),
    "fig_4_31": dict(kind="eta_profile", inputs=["equal", "run_equal_long"], var=["eta_gk_covariance", "eta_theory", "eta_enskog"],
                     transverse="run_equal_long", profile=True, mirror=True, profile_rows=10,
                     caption="Estimate of eta against the dilute theory with the local temperature (4.21), with "
                             "granpost's better answers: Enskog's viscosity at each cell's packing fraction and "
                             "temperature, the viscosity of the whole channel from the decay of its transverse "
                             "momentum currents (band: jackknife error), and its profile eta(y) from the decay of "
                             "the channel's first six momentum modes on 10 rows (diamonds at each row's window, "
                             "jackknife errors; each row is an average of eta over a window about 2 diameters wide "
                             "at half maximum, with a quarter to a half of its weight in side lobes, most next to "
                             "the walls, where the modes see no viscosity; the system averaged with its mirror "
                             "image, the walls being equal; taken to k -> 0 with xi^2 = 0.34 fitted to the modes, whose "
                             "fall with k also carries the profile's shape; fig_4_31_c validates it on a uniform "
                             "fluid, docs/pressure.md between walls with and without gravity). Run equal_long: the same system "
                             "over 4000 time units. The per-cell Green-Kubo estimates are near zero, as the thesis's: summed to half "
                             "the series, a cell's stress autocorrelation integrates to about zero, the box's too, and "
                             "a cell smaller than the box loses its momentum to its neighbours (fig_4_31_b shows it "
                             "cell size by cell size; docs/pressure.md); " + _EQ + "."),
    "fig_4_31_b": dict(kind="gk_cells", inputs=["gk_grids", "run_periodic"], transverse="run_periodic",
                       title="Beside figure 4.31 (granpost): per-cell Green-Kubo against cell size",
                       caption="Why a per-cell Green-Kubo viscosity comes out near zero, measured on 250 elastic "
                               "discs at phi = 0.5, fully periodic (run periodic), on n x n cells: (a) the "
                               "integral of a cell's shear-stress autocorrelation up to each lag (line-of-centres "
                               "stress, mean over the cells); (b) its plateau within 20 mean free times and its "
                               "value summed to half the series, as the thesis sums, against the cell side, beside "
                               "the box's viscosity (Einstein-Helfand) and the transverse-current viscosity. The "
                               "whole box (1 x 1) reaches the viscosity; smaller cells reach less, because a cell's "
                               "own stress misses its correlations with the neighbouring cells, and then lose it as "
                               "momentum diffuses out of the cell. Summed to half the series (the thesis's kappa = "
                               "0.5) it falls to about zero in cells smaller than the box, and in the box itself it "
                               "is mostly noise: beyond a lag of 10 the running integral of (a) wanders by +- 0.4."),
    "fig_4_31_c": dict(kind="eta_profile_check", inputs=["run_periodic_long"], rows=10,
                       title="Beside figure 4.31 (granpost): the viscosity profile of a uniform fluid",
                       caption="Validation of the viscosity profile of fig. 4.31 on 250 elastic discs at phi = 0.5, "
                               "fully periodic (run periodic_long, 3200 time units): (a) eta(y) on 10 rows from the "
                               "decay of the momentum modes cos and sin(2 pi n y / L), n = 1-3, taken to k -> 0 "
                               "(docs/pressure.md, Viscosity profile), against the k -> 0 transverse-current "
                               "viscosity of the whole box and Enskog's viscosity (2D, first Sonine); the fluid is "
                               "uniform, so every row must give the same eta within its error; (b) the windows "
                               "that four of the rows average eta over: what the profile resolves."),
    "fig_5_1": dict(kind="snapshot", inputs=["run_few"], grid="few", arrows=True,
                    caption="The few-disc system at one instant; arrows: velocities; dotted lines: the cells."),
    "fig_5_2": dict(kind="maps", inputs=["few"], var=["mass", "kinetic_energy", "momentum:x", "momentum:y"],
                    caption="Time-mean fields per cell: (a) mass, (b) energy, (c) x momentum, (d) y momentum."),
    "fig_5_3": dict(kind="quiver", inputs=["few"], var=["velocity"], titles=["time-mean velocity"],
                    caption="Velocity field per measurement cell."),
    "fig_5_4": dict(kind="balance_panels", inputs=["few"],
                    caption="Balances term by term in the central cell: (a) mass, (b) energy, (c) x momentum, "
                            "(d) y momentum."),
    "fig_5_5": dict(kind="maps", inputs=["few"], var=["T1", "T2"],
                    caption="Granular temperature per cell."),
    "fig_5_6": dict(kind="pressure_components", inputs=["few"],
                    caption="Time-mean P_col and P_kin per cell, components (a) xx, (b) xy, (c) yx, (d) yy."),
    "fig_5_7": dict(kind="eos", inputs=["few"],
                    caption="Scalar pressure per cell: (a) p against n T, (b) p/(nT) against H."),
    "fig_5_8": dict(kind="eta_profile", inputs=["few", "run_few"], var=["eta_gk_unbiased", "eta_gk_covariance", "eta_theory",
                                                                      "eta_enskog"],
                    transverse="run_few", modes=(1, 2), transverse_mode=1, profile=True, profile_modes=3,
                    profile_extrapolate=False,
                    caption="eta_GK with the unbiased estimator (3.27), the covariance estimator and the dilute "
                            "theory, with Enskog's viscosity at each cell's packing fraction and temperature, the "
                            "apparent viscosity of the channel's longest transverse momentum wave (band: jackknife "
                            "error) and the profile from its first three momentum modes at their own wave numbers "
                            "(diamonds: each row an average over the window drawn at its peak, about a disc wide at "
                            "half maximum; not taken to k -> 0, which a box of three layers does not allow). In a "
                            "4 x 4 box the longest wave is 8 diameters long (k = 0.79): the response of three layers of discs at that scale, not a "
                            "hydrodynamic viscosity, and the profile cannot resolve a row."),
    # ---------------------------------------------------------------- chapter 6: a sphere between cells
    "fig_6_1": dict(kind="exact_crossing", inputs=[], split=2, dimension=3,
                    caption="Portion of a sphere in each cell over time as it passes, at constant height and speed "
                            "R/T, from one cell to the next (cells spanning the box's height); its centre crosses the "
                            "cell wall at t = 0."),
    "fig_6_2": dict(kind="exact_crossing", inputs=[], split=4, dimension=3,
                    caption="A sphere passing near a corner of four cells at constant height (the path of fig. 2.5): "
                            "the portion in each cell over time; its centre passes from one cell to the diagonal one "
                            "at t = 0."),
    # ---------------------------------------------------------------- chapter 7: the vibrated shallow box
    "fig_7_1": dict(kind="side_view", inputs=["run_vibrated"],
                    caption="The shallow box vibrated vertically, seen from the side: spheres of diameter 1 between a "
                            "floor and a ceiling 1.85 apart that move together as A sin(omega t) (A = 0.01, omega = "
                            "10); the shaded bands are the heights each plate sweeps."),
    "fig_7_2": dict(kind="snapshot", inputs=["run_vibrated"], grid="vibrated",
                    caption="The 3D system of 400 spheres in a box periodic in x and y, seen from above: the outline "
                            "of each sphere and its centre; dotted lines: the measurement cells (19 x 19, none in z)."),
    "fig_7_3": dict(kind="cell_series", inputs=["vibrated"], var="mass", cells=("bottom", "central"),
                    caption="Mass in a cell over time: (a) a cell of the lowest row (y), (b) the central cell."),
    "fig_7_4": dict(kind="profile_stats", inputs=["vibrated"], var="mass",
                    caption="Statistics of the mass per cell: (a) time mean, bars spanning the least and largest means "
                            "of the cells of one row (y), (b) standard deviation."),
    "fig_7_5": dict(kind="cell_series", inputs=["vibrated"], var="momentum", component="x", cells=("bottom", "central"),
                    caption="x momentum in a cell over time: (a) a cell of the lowest row, (b) the central cell."),
    "fig_7_6": dict(kind="profile_stats", inputs=["vibrated"], var="momentum", component="x",
                    caption="Statistics of the x momentum per cell: (a) time mean, (b) standard deviation."),
    "fig_7_7": dict(kind="cell_series", inputs=["vibrated"], var="momentum", component="y", cells=("bottom", "central"),
                    caption="y momentum in a cell over time: (a) a cell of the lowest row, (b) the central cell."),
    "fig_7_8": dict(kind="profile_stats", inputs=["vibrated"], var="momentum", component="y",
                    caption="Statistics of the y momentum per cell: (a) time mean, (b) standard deviation."),
    "fig_7_9": dict(kind="cell_series", inputs=["vibrated"], var="momentum", component="z", cells=("bottom", "central"),
                    caption="z (vertical) momentum in a cell over time: (a) a cell of the lowest row, (b) the central "
                            "cell."),
    "fig_7_10": dict(kind="profile_stats", inputs=["vibrated"], var="momentum", component="z",
                     caption="Statistics of the z momentum per cell: (a) time mean, (b) standard deviation."),
    "fig_7_11": dict(kind="quiver", inputs=["vibrated"], var=["momentum", "velocity"],
                     caption="Time-mean fields in the xy plane per cell of the vibrated box: (a) momentum, (b) velocity."),
    "fig_7_12": dict(kind="cell_series", inputs=["vibrated"], var="kinetic_energy", cells=("bottom", "central"),
                     caption="Kinetic energy K_3D in a cell over time: (a) a cell of the lowest row, (b) the central "
                             "cell."),
    "fig_7_13": dict(kind="profile_stats", inputs=["vibrated"], var="kinetic_energy",
                     caption="Statistics of K_3D per cell: (a) time mean, (b) standard deviation."),
    "fig_7_14": dict(kind="cell_series", inputs=["vibrated"], var="potential_energy", cells=("bottom", "central"),
                     caption="Potential energy U_3D (m g z over each sphere's volume, z from the bottom of the box) in a "
                             "cell over time: (a) a cell of the lowest row, (b) the central cell."),
    "fig_7_15": dict(kind="profile_stats", inputs=["vibrated"], var="potential_energy",
                     caption="Statistics of U_3D per cell: (a) time mean, (b) standard deviation."),
    "fig_7_16": dict(kind="temperature_map", inputs=["vibrated"],
                     caption="Temperature T2 per cell, time mean."),
    "fig_7_17": dict(kind="temperature_profile", inputs=["vibrated"], var=["T2_xy", "T2_z"],
                     titles=["in-plane and vertical temperatures"],
                     caption="Temperature in the horizontal plane, T_xy (the two horizontal components, / 2), and in "
                             "the vertical direction, T_z, measured separately; T2 = (2 T_xy + T_z) / 3."),
    "fig_7_18": dict(kind="balance_split", inputs=["vibrated"], window=5.0,
                     groups=[[("mass_change", "change ΔM"), ("mass_flux", "flux (exact)")]],
                     titles=["mass"],
                     caption="Mass balance term by term in the central cell over five time units: the change equals "
                             "the flux (the exact estimator closes it to round-off)."),
    "fig_7_19": dict(kind="balance_split", inputs=["vibrated"], window=5.0, component="x",
                     groups=[[("momentum_change", "change ΔP_x"), ("momentum_collision", "collisions"),
                              ("momentum_flux", "flux (exact)")]], titles=["x momentum"],
                     caption="x-momentum balance term by term in the central cell over five time units (no wall or "
                             "gravity term acts along x)."),
    "fig_7_20": dict(kind="balance_split", inputs=["vibrated"], window=5.0, component="y",
                     groups=[[("momentum_change", "change ΔP_y"), ("momentum_collision", "collisions"),
                              ("momentum_flux", "flux (exact)")]], titles=["y momentum"],
                     caption="y-momentum balance term by term in the central cell over five time units."),
    "fig_7_21": dict(kind="balance_split", inputs=["vibrated"], window=5.0, component="z",
                     groups=[[("momentum_change", "change ΔP_z"), ("momentum_collision", "collisions between grains"),
                              ("momentum_flux", "transport (flux)")],
                             [("momentum_change", "change ΔP_z"), ("momentum_wall", "plates F_Pz"),
                              ("momentum_gravity", "gravity F_g")]],
                     titles=["grain collisions and transport", "plates and gravity"],
                     caption="Terms of the z-momentum balance in the central cell, in two panels, the change ΔP_z in "
                             "both: (a) collisions between grains and transport by the flow, (b) the source terms of "
                             "the collisions with the plates, F_Pz, and of gravity, F_g."),
    "fig_7_22": dict(kind="balance_split", inputs=["vibrated"], window=5.0,
                     groups=[[("energy_change", "change ΔK"), ("energy_collision", "collisions between grains"),
                              ("energy_flux", "transport (flux)"), ("energy_gravity", "work of gravity")],
                             [("potential_energy_change", "change ΔU"), ("potential_energy_flux", "transport of U"),
                              ("potential_energy_gravity", "from K (work of gravity)"),
                              ("energy_wall", "plates F_E (on K)")]],
                     titles=["kinetic energy", "potential energy and the plates"],
                     caption="Terms of the energy balance in the central cell over time: (a) the kinetic energy and "
                             "the collisions between grains, (b) the potential energy and the collisions with the "
                             "plates."),
    "fig_7_23": dict(kind="pressure_components", inputs=["vibrated"], components=["xy", "zx", "xz"],
                     caption="Row means of the collisional and kinetic pressure tensors, off-diagonal components: "
                             "(a) xy (like yx), (b) zx (like zy), (c) xz (like yz); collisional with the thesis's "
                             "definition and with the line-of-centres stress (granpost)."),
    "fig_7_24": dict(kind="pressure_components", inputs=["vibrated"], components=["xx", "zz"],
                     caption="Row means of the collisional and kinetic pressure tensors, diagonal components: (a) xx "
                             "(like yy), (b) zz."),
    "fig_7_25": dict(kind="eos", inputs=["vibrated"],
                     caption="Scalar pressure per cell against the equation of state: (a) p against n T2, (b) p/(n T2) "
                             "against Carnahan–Starling at the cell's packing fraction (volume of the cell: its base "
                             "times the box height, the plates' sweep included). The thesis's collisional pressure "
                             "gives p close to n T2; the line-of-centres stress (granpost) recovers the collisional "
                             "part. The bulk equation of state is not expected to hold exactly: the plates confine "
                             "the spheres to 0.85 diameters in height and gravity packs them towards the floor."),
    "fig_7_26": dict(kind="eta_components", inputs=["vibrated"], pairs=[["xy", "yx", "zx"], ["zy", "xz", "yz"]],
                     caption="Shear viscosity from single components of the total pressure tensor, Green–Kubo with the "
                             "unbiased estimator (3.27), the first and third curves of each panel shifted a little "
                             "sideways: (a) xy, yx and zx, (b) zy, xz and yz; thesis's and line-of-centres stress."),
    # ---------------------------------------------------------------- appendix B: the elastic/inelastic split
    "fig_B_1": dict(kind="split_profiles", inputs=["equal"], panels=[("energy collision term", "energy_collision", None)],
                    caption="The energy sink broken down, time mean by row, in the 2D system between thermal walls at "
                            "equal temperature (T1 = T2 = 1, q = 0.01): the collision term of the energy balance, its "
                            "elastic part (an exchange between cells) and its inelastic part (the loss, <= 0)."),
    "fig_B_2": dict(kind="split_profiles", inputs=["equal"],
                    panels=[("xx", "pressure_collisional_thesis", "xx"), ("yy", "pressure_collisional_thesis", "yy"),
                            ("xy", "pressure_collisional_thesis", "xy"), ("yx", "pressure_collisional_thesis", "yx")],
                    caption="Time means per row of P^elas and P^inel (thesis's collisional stress) in the 2D system "
                            "with thermal walls of equal temperature: (a) xx, (b) yy, (c) xy, (d) yx; P^inel = -q "
                            "P^elas with q = 0.01."),
    "fig_B_3": dict(kind="split_profiles", inputs=["vibrated"],
                    panels=[("x", "momentum_collision", "x"), ("y", "momentum_collision", "y"),
                            ("z", "momentum_collision", "z")],
                    caption="Time mean of each member of the identity (B.7), the collision term of the momentum "
                            "balance and its elastic and inelastic parts, in the vibrated box: (a) x, (b) y, (c) z."),
    "fig_B_4": dict(kind="split_profiles", inputs=["vibrated"],
                    panels=[("energy collision term", "energy_collision", None)],
                    caption="The energy sink broken down, time mean by row, in the vibrated box: the collision term "
                            "of the energy balance and its elastic and inelastic parts."),
    "fig_B_5": dict(kind="split_profiles", inputs=["vibrated"],
                    panels=[(c, "pressure_collisional_thesis", c) for c in ("xx", "yy", "xy", "yx", "zx", "zy")],
                    caption="Time means per row of the elastic and inelastic pressure tensors P^elas and P^inel "
                            "(thesis's collisional stress) in the vibrated box: (a) xx, (b) yy, (c) xy, (d) yx, "
                            "(e) zx, (f) zy."),
    # ---------------------------------------------------------------- appendix C: the structure factor
    "fig_C_1": dict(kind="kernel_transform", inputs=[], dimension=2,
                    caption="G_2D(kR) = 2 J_1(kR)/kR, the delta - Theta scaling in two dimensions: S^Theta(k) = "
                            "G_2D(kR)^2 S^delta(k) (C.5); its integral over kR is 2 and that of its square 16/(3 pi) "
                            "(C.7)."),
    "fig_C_2": dict(kind="kernel_transform", inputs=[], dimension=3,
                    caption="G_3D(kR) = 3 (sin kR - kR cos kR)/(kR)^3, the delta - Theta scaling in three dimensions "
                            "(C.15); its integral over kR is 3 pi/4 and that of its square 3 pi/5."),
}


def figure_number(name: str) -> str:
    """The thesis's number of the figure ``name``: ``"fig_4_27"`` -> ``"4.27"``."""
    return ".".join(name.split("_")[1:])


def _rst_escape(text: str) -> str:
    """Plain text as reStructuredText: the characters that start inline markup escaped
    (``|Er2|`` would otherwise be a substitution reference, an error box in the report)."""
    for ch in ("\\", "|", "*", "`", "_"):
        text = text.replace(ch, "\\" + ch)
    return text


def caption_text(name: str, note: str = "") -> str:
    """The report caption of figure ``name`` (reStructuredText, the caption's text escaped), with
    ``note`` (what the workflow ran: system, cells, time window) after it."""
    head = SPECS[name].get("title") or f"Figure {figure_number(name)} of the thesis"
    tail = f" {_rst_escape(note)}" if note else ""
    return f"{head}. {_rst_escape(SPECS[name]['caption'])}{tail}\n"


def write_captions(directory: str | Path, notes: dict[str, str] | None = None) -> dict[str, Path]:
    """Write each figure's caption to ``directory``/NAME.rst (only where it changed).

    Parameters
    ----------
    directory : str or pathlib.Path
        Where the ``.rst`` files go.
    notes : dict, optional
        Figure name -> a sentence put after its caption (what the workflow ran for it).

    Returns
    -------
    dict
        Figure name -> caption file.
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    out = {}
    for name in SPECS:
        path = directory / f"{name}.rst"
        text = caption_text(name, (notes or {}).get(name, ""))
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
        out[name] = path
    return out
