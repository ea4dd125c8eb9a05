"""The controller node: bsmc_controller."""
