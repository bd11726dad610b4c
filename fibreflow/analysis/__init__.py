"""Post-processing of run directories: packing fraction (sensor cell and whole bed), profiles,
orientation statistics, contacts; stored in results.h5 (docs/results.md)."""
