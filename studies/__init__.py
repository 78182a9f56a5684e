"""Studies, figures, report and the gaitsynth command."""
