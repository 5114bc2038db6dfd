"""hev's Optuna sweeper, registered with Hydra (plugins must live in the `hydra_plugins`
namespace); the code is the stage layer's `hevems_pipelines.search`."""
