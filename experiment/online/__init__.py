"""The study online: `export_online` writes a static jsPsych experiment (JATOS-ready) of a protocol
and its stimulus set; `import_online` turns its results into the BIDS records run_session writes."""
