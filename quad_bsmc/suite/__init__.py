"""
The paper's experiments as one suite (quad_bringup --suite NAME, quad_bsmc.apps.suite).

    runner   fly each run of config/scenarios.yaml's suite: in-process or through the graph
    claims   the paper's numbers and claims, checked against ours
    report   README.md (Markdown) and results.json of a suite's results
    figures  the per-run figures (quad_bsmc.plots) and the cross-run ones
"""
