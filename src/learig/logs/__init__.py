"""Evidence: the MCAP writer and reader, the result record and the reports."""
