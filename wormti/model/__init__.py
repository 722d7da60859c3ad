"""What is simulated: the well, the string, the tools, the case, and case files. Frozen, validated, SI."""
