/* UNCERTIFIED: this controller failed its closed-loop certificate (manifest.json,
 * 'certificate'), first: @FAILURE@
 * It was written with --allow-uncertified. Define @MACRO@_ACCEPT_UNCERTIFIED to build it anyway. */
#ifndef @MACRO@_ACCEPT_UNCERTIFIED
#error "@NAME@: uncertified controller (see manifest.json 'certificate'); define @MACRO@_ACCEPT_UNCERTIFIED to accept it"
#endif
#define @MACRO@_UNCERTIFIED 1
