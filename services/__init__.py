# Pipeline stages (issue 4).
