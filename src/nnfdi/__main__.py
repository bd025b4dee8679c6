from nnfdi.cli import main

main()
