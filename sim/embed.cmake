# Writes OUT, a C++ file defining farm::sim::detail::<NAME> (default kBuiltinVocabulary) with the
# bytes of IN. The bytes are a char array, not a string literal: compilers need not accept string
# literals longer than 65536 characters (clang warns, -Woverlength-strings, an error under
# -Werror), and the embedded files are longer.
if(NOT DEFINED NAME)
  set(NAME kBuiltinVocabulary)
endif()
file(READ ${IN} hex HEX)
string(REGEX REPLACE "([0-9a-f][0-9a-f])" "'\\\\x\\1'," bytes "${hex}")
get_filename_component(label ${IN} NAME)
file(WRITE ${OUT} "// Generated from ${label} by sim/embed.cmake. Do not edit.\n"
  "#include <string_view>\nnamespace farm::sim::detail {\n"
  "extern const std::string_view ${NAME};\n"
  "namespace {\nconstexpr char ${NAME}_bytes[] = {${bytes}'\\0'};\n}\n"
  "const std::string_view ${NAME}(${NAME}_bytes, sizeof ${NAME}_bytes - 1);\n}\n")
