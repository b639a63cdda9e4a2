"""Everything that draws: matplotlib figures, the diagram graphs and the 3D
Meshcat animation. viz imports from the layers below it (params, plant,
controllers, trajectories, simulation, analysis, scenarios, rider); none of
them imports viz at module level, and importing them loads no matplotlib
(tests/test_layers.py). A new figure touches viz/ only.

    common     save_figure and the panels several figures share
    open_loop  the open-loop release
    tracking   one tracking run (Fig. 6), C against C-bar (Figs. 8-9), the study (Fig. 7)
    gyro       the gyro scenarios (Figs. 10-11) and the orbit feasibility
    analysis   eigenvalues against speed, root loci, the roll-gain map
    roa        regions of attraction and Fig. 4
    rider      the bikebot-rider run on the "8"
    diagrams   the closed-loop graphs (Drake's GetGraphvizString)
    animation  the Meshcat animation, exported as one offline HTML file

This package imports none of them: ``from bikebot_drake.viz.tracking import
plot_tracking``.
"""
