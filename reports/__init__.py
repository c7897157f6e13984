"""The face of touchability: the command line, the batch over datasets, figures and PDF reports."""
